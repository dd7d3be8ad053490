# The Bandai-Namco-Research motion dataset BVH files: position channels on every joint (read
# as the joint's translation), names with _L / _R suffixes; the file's root (`joint_Root`)
# is not needed. Y up, centimetres; the facing direction comes from the feet (anterior).
name: bandai
description: Bandai-Namco motion dataset BVH joints (Hips, UpperLeg_L, ...; Y up, cm)
source: Bandai-Namco-Research-Motiondataset BVH joint names
keypoints: [Hips, Spine, Chest, Neck, Head, Shoulder_L, UpperArm_L, LowerArm_L, Hand_L,
            Shoulder_R, UpperArm_R, LowerArm_R, Hand_R, UpperLeg_L, LowerLeg_L, Foot_L, Toes_L,
            UpperLeg_R, LowerLeg_R, Foot_R, Toes_R]
derived:
  mid_hip: [UpperLeg_L, UpperLeg_R]
  mid_shoulder: [UpperArm_L, UpperArm_R]
  mid_spine: [mid_hip, mid_shoulder]
targets:
  Hip: mid_hip
  RHip: UpperLeg_R
  RKnee: LowerLeg_R
  RAnkle: Foot_R
  LHip: UpperLeg_L
  LKnee: LowerLeg_L
  LAnkle: Foot_L
  Spine: mid_spine
  Thorax: mid_shoulder
  Nose: Head
  Head: Head
  LShoulder: UpperArm_L
  LElbow: LowerArm_L
  LWrist: Hand_L
  RShoulder: UpperArm_R
  RElbow: LowerArm_R
  RWrist: Hand_R
anterior: [[Foot_L, Toes_L], [Foot_R, Toes_R]]
default_up_axis: y
default_forward_axis: null
default_units: cm
