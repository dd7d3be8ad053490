# experiments/train_through_layer.py: a keypoint refiner trained through KinePoseLayer.
#   python experiments/train_through_layer.py [--steps 40] [--beta 0.05]
steps: 40
noise: 0.03          # keypoint noise std, m
beta: 0.05           # weight of the plausibility loss
lr: 0.003
batch: 4
seed: 0
threads: 1
