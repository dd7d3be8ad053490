# kinepose19 with ranges of motion (ROMs) of healthy adults, instead of the paper's.
#
# Same joints, rest pose, targets and loss vectors as kinepose19.yaml (see it for the schema);
# only the `rom` entries and the shoulders' Cardan order (yzx, see below) differ. Use it for
# real clips (pose estimators, motion capture): the paper's spine (+-0.05 rad) and clavicle
# (+-0.2 rad) ROMs bind in 85-97 % of frames there.
# Keep kinepose19 for the paper's protocol (its synthetic motion is drawn inside those ROMs).
#
# Source of the values: the normal adult ROMs of the American Academy of Orthopaedic
# Surgeons, "Joint Motion: Method of Measuring and Recording" (AAOS, 1965), as tabulated in
# Norkin C.C., White D.J., "Measurement of Joint Motion: A Guide to Goniometry" (F.A. Davis),
# Appendix A. Soucie J.M. et al., "Range of motion measurements: reference values and a
# database for comparison studies", Haemophilia 17 (2011) 500-507, measured hip, knee,
# shoulder flexion and elbow ranges of 674 healthy subjects; for adults (20-44 y) they are
# within a few degrees of, or above, the AAOS values used here (knee and elbow flexion
# slightly above), so these bounds do not cut off normal adults.
#
# Mapping (degrees -> radians on this chain's axes; sign = right-hand rule about the local
# axis; left/right mirror). AAOS value -> bound:
#   Hip     x (lateral axis): flexion 120 -> -2.094, extension 30 -> +0.524
#           y (long axis of the thigh at rest): medial/lateral rotation 45/45 -> +-0.785
#           z (anterior axis): abduction 45, adduction 30; right: +z = adduction
#           -> [-0.785, 0.524]; left: +z = abduction -> [-0.524, 0.785]
#   Knee    y (lateral axis): flexion 135 -> [0, 2.356] (0 = straight, no hyperextension)
#   Spine   thoracolumbar flexion 80, extension 25, lateral bending 35, rotation 45, split
#           equally over SpineLow and SpineUp (one shared angle set, applied twice):
#           x (rightward axis): flexion 40 -> -0.698, extension 12.5 -> +0.218;
#           y (anterior axis): lateral bending 17.5 -> +-0.305; z (vertical): 22.5 -> +-0.393
#   Neck    cervical flexion / extension 45 / 45 -> x +-0.785; lateral flexion 45 -> y +-0.785
#           (the chain has no neck rotation: the head-neck vector cannot see it)
#   Clavicle  sternoclavicular ranges of Neumann D.A., "Kinesiology of the Musculoskeletal
#           System" (2nd ed., Mosby 2010), ch. 5 (the clavicle's motion at the SC joint, from
#           its resting position): elevation 45, depression 10, protraction and retraction
#           15-30 each (the upper value, 30, used). Axes: z (anterior axis): +z lifts the left
#           clavicle, lowers the right -> left [-0.175, 0.785], right [-0.785, 0.175];
#           y (vertical axis): +y retracts the left, protracts the right -> +-0.524 both.
#           (Was +-0.35 rad about both axes, an engineering choice, which bound on most
#           frames of the shared real clips.) The SC axial rotation is not a DOF here.
#   Shoulder  euler yzx (extrinsic = intrinsic XZY: flexion about the lateral axis, then
#           abduction in the flexed plane, then rotation about the humerus; one of the
#           sequences compared by Senk M., Cheze L., Clin Biomech 21 (2006) S3-S8, with
#           its gimbal lock at 90 deg abduction). The chain's default
#           xyz has its gimbal lock (middle angle 90 deg) exactly at the anatomical neutral
#           below (y = +-90 deg), where x and z turn about one axis and a fit slides along
#           that line onto both bounds (CMU 01_01: 56 % of frames on ShoulderL.z's bound).
#           The ROM values below are unchanged.
#           x (lateral axis): flexion 180 -> -3.142, extension 60 -> +1.047;
#           z (anterior axis): abduction 180 -> +3.142 left / -3.142 right, adduction 30 ->
#           -0.524 left / +0.524 right; y (vertical at rest): this chain's elbow hinge turns
#           about the anterior axis, so the anatomical neutral (forearm flexing forward) is
#           y = +90 deg (left) / -90 deg (right); lateral rotation 90 from there -> +3.142 /
#           -3.142; the paper's medial limit (-0.2 / +0.2 rad, beyond AAOS's 70 deg medial)
#           is kept, since the Cardan angles of this chain do not separate axial rotation
#           from elevation and the paper's rest pose (y = 0) must stay inside.
#   Elbow   z: flexion 150 -> [-2.618, 0] left, [0, 2.618] right (0 = straight).
name: kinepose19_adult
units: m
euler: xyz
keypoint_format: h36m17
joints:
  - {name: Pelvis,    parent: null,      position: [0.0,  0.0,  0.0],     type: root}
  - {name: HipR,      parent: Pelvis,    position: [0.0, -0.08, 0.0],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.094, 0.524], y: [-0.785, 0.785], z: [-0.785, 0.524]}}
  - {name: KneeR,     parent: HipR,      position: [0.0, -0.08, -0.432],
     rom: {y: [0.0, 2.356]}}
  - {name: AnkleR,    parent: KneeR,     position: [0.0, -0.08, -0.865],  axes: [[0, 0, 1], [1, 0, 0], [0, 1, 0]], type: fixed}
  - {name: HipL,      parent: Pelvis,    position: [0.0,  0.08, 0.0],     axes: [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
     rom: {x: [-2.094, 0.524], y: [-0.785, 0.785], z: [-0.524, 0.785]}}
  - {name: KneeL,     parent: HipL,      position: [0.0,  0.08, -0.432],
     rom: {y: [0.0, 2.356]}}
  - {name: AnkleL,    parent: KneeL,     position: [0.0,  0.08, -0.865],  axes: [[0, 0, 1], [1, 0, 0], [0, 1, 0]], type: fixed}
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
