# Training hyperparameters: the refiner's learning rate and plausibility weight, each trial a
# short `kinepose-lightning fit` of configs/experiments/refiner.yaml (overrides in args),
# objective its last val_mpjas (rad; downstream IK on held-out synthetic sequences).
#   kinepose sweep configs/sweeps/refiner_lr.yaml --trials 6 --out sweeps/refiner_lr
name: refiner_lr
direction: minimize
sampler: {type: tpe, seed: 0}
objective:
  kind: train
  data:
    config: ../experiments/refiner.yaml
    metric: val_mpjas
    args: ["--trainer.max_epochs=2", "--trainer.check_val_every_n_epoch=1",
           "--trainer.enable_model_summary=false"]
space:
  model.lr: {type: float, low: 0.0003, high: 0.01, log: true}
  model.plausibility_weight: {type: categorical, choices: [0.0, 0.1, 0.3]}
