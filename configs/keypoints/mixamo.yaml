# Mixamo-style rigs (Adobe Mixamo characters, and the many rigs that copy its names), as BVH:
# the joints every such rig has (fingers, HeadTop_End and toe ends vary and are not needed).
# A namespace prefix (`mixamorig:Hips`) is dropped by the BVH reader. Y up, facing +Z,
# centimetres as Mixamo exports them.
name: mixamo
description: Mixamo-style BVH joints (Hips, LeftUpLeg, ...; Y up, cm)
source: Mixamo rig joint names (Hips, Spine, Spine1, Spine2, Neck, Head, LeftShoulder, LeftArm, ...)
keypoints: [Hips, Spine, Spine1, Spine2, Neck, Head, LeftShoulder, LeftArm, LeftForeArm,
            LeftHand, RightShoulder, RightArm, RightForeArm, RightHand, LeftUpLeg, LeftLeg,
            LeftFoot, LeftToeBase, RightUpLeg, RightLeg, RightFoot, RightToeBase]
# as for CMU: the pelvis is the mid-point of the hip joints, the thorax that of the shoulders
derived:
  mid_hip: [LeftUpLeg, RightUpLeg]
  mid_shoulder: [LeftArm, RightArm]
  mid_spine: [mid_hip, mid_shoulder]
targets:
  Hip: mid_hip
  RHip: RightUpLeg
  RKnee: RightLeg
  RAnkle: RightFoot
  LHip: LeftUpLeg
  LKnee: LeftLeg
  LAnkle: LeftFoot
  Spine: mid_spine
  Thorax: mid_shoulder
  Nose: Head
  Head: Head
  LShoulder: LeftArm
  LElbow: LeftForeArm
  LWrist: LeftHand
  RShoulder: RightArm
  RElbow: RightForeArm
  RWrist: RightHand
anterior: [[LeftFoot, LeftToeBase], [RightFoot, RightToeBase]]
default_up_axis: y
default_forward_axis: z
default_units: cm
