# Joints of the CMU Graphics Lab motion-capture BVH files (the 31-joint skeleton of the
# cmu-mocap BVH conversion, e.g. 01_01.bvh), in the order `kinepose_torch.io.read_bvh` lists
# them: file order, End Sites as `<parent>_End` right after their parent's subtree.
# Positions from `BvhMotion.joint_positions()` are in the files' units (0.0564444 m per
# unit: 1/0.45 inch, the scale the cmu-mocap conversion documents), Y up, subject facing +Z;
# `metres_per_unit` turns them into metres.
name: cmu_bvh
description: CMU mocap BVH joints (Y up, ~0.0564 m per unit)
source: CMU Graphics Lab Motion Capture Database, BVH conversion (Hips, LHipJoint, ...)
keypoints: [Hips, LHipJoint, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase, LeftToeBase_End,
            RHipJoint, RightUpLeg, RightLeg, RightFoot, RightToeBase, RightToeBase_End,
            LowerBack, Spine, Spine1, Neck, Neck1, Head, Head_End, LeftShoulder, LeftArm,
            LeftForeArm, LeftHand, LeftFingerBase, LFingers, LFingers_End, LThumb, LThumb_End,
            RightShoulder, RightArm, RightForeArm, RightHand, RightFingerBase, RFingers,
            RFingers_End, RThumb, RThumb_End]
# CMU's Hips joint sits above the hip joints and its Neck below the shoulders, so the
# pelvis is the mid-point of the hip joints and the thorax that of the shoulders (as for
# COCO), which puts the chain's link directions where the kinepose19 chain has them.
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
  Head: Head_End
  LShoulder: LeftArm
  LElbow: LeftForeArm
  LWrist: LeftHand
  RShoulder: RightArm
  RElbow: RightForeArm
  RWrist: RightHand
anterior: [[LeftFoot, LeftToeBase], [RightFoot, RightToeBase]]
default_up_axis: y
default_forward_axis: z
default_units: normalized
metres_per_unit: 0.0564444
