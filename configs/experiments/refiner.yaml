# Refiner of a lifter's noisy keypoint windows (kinepose-lightning fit --config THIS).
# Synthetic protocol clips (per_speed x 3 speeds x {bent, extended & bent}) with lifter-like
# corruption; held-out clips validate by the downstream IK accuracy (val_mpjas, rad) against
# the fit of the noisy input (val_mpjas_input). Override anything on the command line, e.g.
#   kinepose-lightning fit --config configs/experiments/refiner.yaml --trainer.max_epochs 3
seed_everything: 0
model:
  hidden: 64
  kernel_size: 5
  layers: 3
  dropout: 0.0
  lr: 0.003
  position_weight: 1.0
  direction_weight: 0.1
  plausibility_weight: 0.1
  plausibility_iters: 20
  plausibility_backward: implicit
  plausibility_windows: 4
  skeleton: kinepose19
  ik_mode: sequence
  ik_method: lm
data:
  synthetic:
    per_speed: 12
    frames: 60
    seed: 0
  window: 30
  stride: 10
  batch_size: 16
  val_fraction: 0.2
  seed: 0
  corruption:
    noise_std: 0.02
    noise_frames: 1.0
    bias_std: 0.005
    drop_prob: 0.02
trainer:
  max_epochs: 12
  check_val_every_n_epoch: 2
  accelerator: cpu
  devices: 1
  log_every_n_steps: 5
  enable_progress_bar: true    # --trainer.enable_progress_bar=false for logs
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: lightning_logs
      name: refiner
checkpoint:
  monitor: val_mpjas
  mode: min
  save_last: true
