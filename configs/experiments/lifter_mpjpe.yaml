# A VideoPose3D-style temporal-convolution lifter (receptive field 27, 64 channels), 2D
# keypoints of real motion capture (Bandai-Namco clips + CMU 01_01) seen by random cameras
# with detector-like errors -> root-relative 3D. Way (a): MPJPE only.
#   kinepose-lightning fit --config configs/experiments/lifter_mpjpe.yaml
# The other ways: lifter_bones.yaml (b), lifter_kinepose.yaml (c); (d) is (a) + KinePose.fit
# (experiments/lifter_study.py runs all four over seeds and evaluates them).
seed_everything: 0
model:
  class_path: kinepose_torch.lightning.lifter_module.LifterModule
  init_args:
    channels: 64
    filter_widths: [3, 3, 3]
    dropout: 0.1
    lr: 0.002
    lr_decay: 0.9
    skeleton: kinepose19_adult
    seed: 0
data:
  class_path: kinepose_torch.lightning.lifter_data.LifterDataModule
  init_args:
    path: ../shared/data/bandai
    keypoint_format: bandai
    bvh_unit_m: 0.01
    extra_train: ../shared/data/cmu_01_01.bvh   # training only (120 fps, every 4th frame)
    window: 16
    receptive_field: 27
    batch_size: 64
    seed: 0
    split:
      test_motions: [guide, slash]
      test_styles: [old, proud, childish]
      val_styles: [sad]
trainer:
  max_epochs: 20
  accelerator: cpu
  devices: 1
  check_val_every_n_epoch: 5
  log_every_n_steps: 10
  enable_progress_bar: false
  enable_model_summary: false
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: lightning_logs
      name: lifter_mpjpe
checkpoint:
  monitor: val_mpjpe
  mode: min
  save_last: true
