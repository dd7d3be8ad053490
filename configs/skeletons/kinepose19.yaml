# The KinePose 19-joint chain (Gildea et al., IMVIP 2022, Fig. 3 and 4).
# Global frame: Z up, X forward (anterior), Y to the subject's left. Metres.
# Rest pose: standing, arms by the sides.
#
# Schema (any chain can be written this way; see README "Skeleton YAML"):
#   name, units, euler (default Cardan order for every joint, scipy convention:
#   lower case = extrinsic about the rest axes, upper case = intrinsic)
#   joints: list, parents before children. Per joint:
#     name      unique string
#     parent    name of an earlier joint (null only for the root)
#     position  rest position [x, y, z] in the global frame
#     axes      optional 3x3 list: rows are the joint's local x, y, z axes written in
#               global coordinates (i.e. the columns of its global rest rotation);
#               default identity
#     type      root (free rotation, rotation-vector parameters) | euler | fixed
#     euler     optional per-joint Cardan order (overrides the default)
#     rom       {x: [lo, hi], y: [lo, hi], z: [lo, hi]} in radians; an axis that is
#               absent is not a DOF (angle 0); [lo, hi] with lo == hi fixes it there
#     dof_group optional name: joints with the same group share one set of angles
#               (the paper's spine: one set applied to SpineLow and SpineUp)
#   targets: joint -> keypoint name in the format named by `keypoint_format`
#   loss_vectors: local: [[from, to], ...] (link directions), global: [[from, to], ...]
name: kinepose19
units: m
euler: xyz
keypoint_format: h36m17
joints:
  - {name: Pelvis,    parent: null,      position: [0.0,  0.0,  0.0],     type: root}
  - {name: HipR,      parent: Pelvis,    position: [0.0, -0.08, 0.0],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.16, 0.59], y: [-0.6, 0.6], z: [-0.3, 0.3]}}
  - {name: KneeR,     parent: HipR,      position: [0.0, -0.08, -0.432],
     rom: {y: [0.0, 2.4]}}
  - {name: AnkleR,    parent: KneeR,     position: [0.0, -0.08, -0.865],  axes: [[0, 0, 1], [1, 0, 0], [0, 1, 0]], type: fixed}
  - {name: HipL,      parent: Pelvis,    position: [0.0,  0.08, 0.0],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.16, 0.59], y: [-0.6, 0.6], z: [-0.3, 0.3]}}
  - {name: KneeL,     parent: HipL,      position: [0.0,  0.08, -0.432],
     rom: {y: [0.0, 2.4]}}
  - {name: AnkleL,    parent: KneeL,     position: [0.0,  0.08, -0.865],  axes: [[0, 0, 1], [1, 0, 0], [0, 1, 0]], type: fixed}
  - {name: SpineLow,  parent: Pelvis,    position: [0.0,  0.0,  0.15],    axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
     rom: {x: [-0.05, 0.05], y: [-0.05, 0.05], z: [-0.05, 0.05]}, dof_group: spine}
  - {name: SpineUp,   parent: SpineLow,  position: [0.0,  0.0,  0.30631], axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
     rom: {x: [-0.05, 0.05], y: [-0.05, 0.05], z: [-0.05, 0.05]}, dof_group: spine}
  - {name: Neck,      parent: SpineUp,   position: [0.0,  0.0,  0.61262], axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
     rom: {x: [-0.5, 0.5], y: [-0.5, 0.5]}}
  - {name: Head,      parent: Neck,      position: [0.0,  0.0,  0.71724], axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]], type: fixed}
  - {name: ClavicleL, parent: SpineUp,   position: [0.0,  0.04, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {y: [-0.2, 0.2], z: [-0.2, 0.2]}}
  - {name: ShoulderL, parent: ClavicleL, position: [0.0,  0.18, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.8, 0.5], y: [-0.2, 2.8], z: [-0.5, 1.6]}}
  - {name: ElbowL,    parent: ShoulderL, position: [0.0,  0.18, 0.22],    axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {z: [-2.5, 0.0]}}
  - {name: WristL,    parent: ElbowL,    position: [0.0,  0.18, -0.04],   type: fixed}
  - {name: ClavicleR, parent: SpineUp,   position: [0.0, -0.04, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {y: [-0.2, 0.2], z: [-0.2, 0.2]}}
  - {name: ShoulderR, parent: ClavicleR, position: [0.0, -0.18, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.8, 0.5], y: [-2.8, 0.2], z: [-1.6, 0.5]}}
  - {name: ElbowR,    parent: ShoulderR, position: [0.0, -0.18, 0.22],    axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {z: [0.0, 2.5]}}
  - {name: WristR,    parent: ElbowR,    position: [0.0, -0.18, -0.04],   type: fixed}
targets:
  Pelvis: Hip
  HipR: RHip
  KneeR: RKnee
  AnkleR: RAnkle
  HipL: LHip
  KneeL: LKnee
  AnkleL: LAnkle
  SpineUp: Spine
  Neck: Thorax
  Head: Head
  ShoulderL: LShoulder
  ElbowL: LElbow
  WristL: LWrist
  ShoulderR: RShoulder
  ElbowR: RElbow
  WristR: RWrist
loss_vectors:
  local:
    - [Pelvis, HipR]
    - [Pelvis, HipL]
    - [HipR, KneeR]
    - [KneeR, AnkleR]
    - [HipL, KneeL]
    - [KneeL, AnkleL]
    - [Pelvis, SpineUp]
    - [SpineUp, Neck]
    - [Neck, Head]
    - [ShoulderL, ElbowL]
    - [ElbowL, WristL]
    - [ShoulderR, ElbowR]
    - [ElbowR, WristR]
  global:
    - [Pelvis, ShoulderL]
    - [Pelvis, ShoulderR]
    - [Pelvis, ElbowL]
    - [Pelvis, ElbowR]
    - [Pelvis, WristL]
    - [Pelvis, WristR]
