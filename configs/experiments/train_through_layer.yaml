# experiments/train_through_layer.py: a keypoint refiner fine-tuned through KinePoseLayer.
#   python experiments/train_through_layer.py [--steps 15] [--beta 0.05]
pretrain: 300        # data-term-only steps before the comparison
steps: 15            # fine-tuning steps of each variant
noise: 0.03          # keypoint noise std, m
beta: 0.05           # weight of the plausibility loss
lr: 0.003
batch: 4
seed: 0
threads: 1
train_per_speed: 16  # bent clips per speed of the training set (x 3 speeds x 2 twins)
