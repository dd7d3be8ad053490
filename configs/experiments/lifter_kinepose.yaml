# Way (c) of the lifter study: lifter_bones.yaml + the KinePose terms through the
# differentiable layer (IK consistency, m; plausibility, rad; the ROMs act through the fit's
# bounds), implicit backward, 32 frames per layer step, every 3rd step from epoch 5 on
# (the cost of a step with the layer: docs/training.md, "The layer's cost in a training step").
#   kinepose-lightning fit --config configs/experiments/lifter_kinepose.yaml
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
    bone_weight: 0.1
    symmetry_weight: 0.1
    consistency_weight: 0.5
    plausibility_weight: 0.1
    layer_frames: 32
    layer_every: 3
    layer_mode: frame
    layer_backward: implicit
    layer_max_iter: 10
    layer_start_epoch: 5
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
      name: lifter_kinepose
checkpoint:
  monitor: val_mpjpe
  mode: min
  save_last: true
