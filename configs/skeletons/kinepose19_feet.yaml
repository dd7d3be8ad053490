# kinepose19_adult with feet: ankle (dorsi/plantar flexion) and subtalar (inversion/eversion)
# joints driven by heel, big-toe and small-toe keypoints (BODY_25, BODY_25B, HALPE_26,
# COCO-WholeBody / COCO_133, MediaPipe heel and foot_index, OpenCap's video keypoints).
#
# Everything above the ankles is kinepose19_adult's (joints, ROMs, Cardan orders, targets,
# loss vectors; see that file for the sources of its ROMs), but the rest positions of the knee and ankle
# centres: 4.7 mm and 15.5 mm posterior, the femur (0.6 deg) and tibia (1.4 deg) of
# LaiUhlrich 2022's generic model, so that the knee and ankle angles are zero where the
# models' are (the line through the joint centres is not their bones' axis). Added per side:
#   AnkleR   1 DOF about the talocrural axis of Inman (1976) as used by OpenSim's gait models
#            (Delp et al. 1990; gait2392, Rajagopal 2015, LaiUhlrich 2022): lateral, tilted
#            ~10 deg down-laterally and ~6 deg posteriorly; + = dorsiflexion.
#            ROM: plantarflexion 50 deg (AAOS 1965, Norkin & White App. A) -> -0.873;
#            dorsiflexion 40 deg -> 0.698: the weight-bearing value (lunge test: Bennell et al.,
#            Aust J Physiother 44 (1998) 175-180, ~40-45 deg in healthy adults), since AAOS's
#            non-weight-bearing 20 deg cuts off real squats (the shared OpenCap squat reaches 28).
#   SubtalarR 1 DOF about Inman's subtalar axis (42 deg up from the sole, 23 deg medial of the
#            foot's long axis; the same models' subtalar joint), + = inversion.
#            ROM: inversion 35 / eversion 15 deg (AAOS 1965) -> [-0.262, 0.611].
#   HeelR, BigToeR, SmallToeR: fixed foot points (the foot is one rigid segment below the
#            subtalar joint). Rest geometry: LaiUhlrich 2022's generic foot (talus, calcaneus
#            origin, metatarsophalangeal joint + toe tips 5.5 / 2 cm distal of it).
#   No mtp joint: heel, big-toe and small-toe keypoints all lie on the calcaneus or the toe
#   tips, so the toes' angle to the midfoot cannot be told from the ankle's; mtp stays neutral.
# Axes in this chain's frame (X forward, Y left, Z up). A format without foot keypoints keeps
# working: the foot DOFs are then unobserved and stay neutral (FitResult.observed says so).
name: kinepose19_feet
units: m
euler: xyz
keypoint_format: h36m17
joints:
  - {name: Pelvis,    parent: null,      position: [0.0,  0.0,  0.0],     type: root}
  - {name: HipR,      parent: Pelvis,    position: [0.0, -0.08, 0.0],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.094, 0.524], y: [-0.785, 0.785], z: [-0.785, 0.524]}}
  - {name: KneeR,     parent: HipR,      position: [-0.0047, -0.08, -0.432],
     rom: {y: [0.0, 2.356]}}
  - {name: AnkleR,    parent: KneeR,     position: [-0.0155, -0.08, -0.865],
     axes: [[0.994472, -0.103383, -0.018373], [0.0, -0.174973, 0.984573], [-0.105003, -0.97913, -0.174005]],
     rom: {z: [-0.873, 0.698]}}
  - {name: SubtalarR, parent: AnkleR,    position: [-0.0643, -0.0879, -0.9069],
     axes: [[0.616679, -0.154336, -0.771937], [0.0, 0.980593, -0.196054], [0.787215, 0.120902, 0.604711]],
     rom: {z: [-0.262, 0.611]}}
  - {name: HeelR,     parent: SubtalarR, position: [-0.0843, -0.0879, -0.9119], type: fixed}
  - {name: BigToeR,   parent: SubtalarR, position: [0.1695, -0.064, -0.9089],   type: fixed}
  - {name: SmallToeR, parent: SubtalarR, position: [0.1345, -0.124, -0.9089],    type: fixed}
  - {name: HipL,      parent: Pelvis,    position: [0.0,  0.08, 0.0],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.094, 0.524], y: [-0.785, 0.785], z: [-0.524, 0.785]}}
  - {name: KneeL,     parent: HipL,      position: [-0.0047,  0.08, -0.432],
     rom: {y: [0.0, 2.356]}}
  - {name: AnkleL,    parent: KneeL,     position: [-0.0155,  0.08, -0.865],
     axes: [[0.994472, 0.103383, -0.018373], [0.0, 0.174973, 0.984573], [0.105003, -0.97913, 0.174005]],
     rom: {z: [-0.873, 0.698]}}
  - {name: SubtalarL, parent: AnkleL,    position: [-0.0643, 0.0879, -0.9069],
     axes: [[0.616679, 0.154336, -0.771937], [0.0, -0.980593, -0.196054], [-0.787215, 0.120902, -0.604711]],
     rom: {z: [-0.262, 0.611]}}
  - {name: HeelL,     parent: SubtalarL, position: [-0.0843, 0.0879, -0.9119], type: fixed}
  - {name: BigToeL,   parent: SubtalarL, position: [0.1695, 0.064, -0.9089],    type: fixed}
  - {name: SmallToeL, parent: SubtalarL, position: [0.1345, 0.124, -0.9089],     type: fixed}
  - {name: SpineLow,  parent: Pelvis,    position: [0.0,  0.0,  0.15],    axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
     rom: {x: [-0.698, 0.218], y: [-0.305, 0.305], z: [-0.393, 0.393]}, dof_group: spine}
  - {name: SpineUp,   parent: SpineLow,  position: [0.0,  0.0,  0.30631], axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
     rom: {x: [-0.698, 0.218], y: [-0.305, 0.305], z: [-0.393, 0.393]}, dof_group: spine}
  - {name: Neck,      parent: SpineUp,   position: [0.0,  0.0,  0.61262], axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
     rom: {x: [-0.785, 0.785], y: [-0.785, 0.785]}}
  - {name: Head,      parent: Neck,      position: [0.0,  0.0,  0.71724], axes: [[0, -1, 0], [1, 0, 0], [0, 0, 1]], type: fixed}
  - {name: ClavicleL, parent: SpineUp,   position: [0.0,  0.04, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {y: [-0.524, 0.524], z: [-0.175, 0.785]}}
  - {name: ShoulderL, parent: ClavicleL, position: [0.0,  0.18, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]], euler: yzx,
     rom: {x: [-3.142, 1.047], y: [-0.2, 3.142], z: [-0.524, 3.142]}}
  - {name: ElbowL,    parent: ShoulderL, position: [0.0,  0.18, 0.22],    axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {z: [-2.618, 0.0]}}
  - {name: WristL,    parent: ElbowL,    position: [0.0,  0.18, -0.04],   type: fixed}
  - {name: ClavicleR, parent: SpineUp,   position: [0.0, -0.04, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {y: [-0.524, 0.524], z: [-0.785, 0.175]}}
  - {name: ShoulderR, parent: ClavicleR, position: [0.0, -0.18, 0.5],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]], euler: yzx,
     rom: {x: [-3.142, 1.047], y: [-3.142, 0.2], z: [-3.142, 0.524]}}
  - {name: ElbowR,    parent: ShoulderR, position: [0.0, -0.18, 0.22],    axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {z: [0.0, 2.618]}}
  - {name: WristR,    parent: ElbowR,    position: [0.0, -0.18, -0.04],   type: fixed}
targets:
  Pelvis: Hip
  HipR: RHip
  KneeR: RKnee
  AnkleR: RAnkle
  HipL: LHip
  KneeL: LKnee
  AnkleL: LAnkle
  HeelR: RHeel
  BigToeR: RBigToe
  SmallToeR: RSmallToe
  HeelL: LHeel
  BigToeL: LBigToe
  SmallToeL: LSmallToe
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
    - [AnkleR, HeelR]
    - [HeelR, BigToeR]
    - [HeelR, SmallToeR]
    - [AnkleL, HeelL]
    - [HeelL, BigToeL]
    - [HeelL, SmallToeL]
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
