# Pose2Sim's COCO_133 marker set (COCO-WholeBody 133 through AlphaPose or RTMPose), as
# Pose2Sim writes it in its triangulated .trc files: the 27 keypoints of Pose2Sim's COCO_133
# skeleton (Pose2Sim/skeletons.py, nodes with an id, in tree order: body, feet, eyes and
# three points per hand; its Hip and Neck nodes have no id and are not written). Pelvis =
# mid-hips, thorax = mid-shoulders, spine = their midpoint, head = mean of nose and eyes.
# Frame: OpenSim's ground (Y up), metres, kept in the outputs.
name: pose2sim_coco133
description: Pose2Sim COCO_133 markers (.trc, Y up, m; no Hip or Neck)
source: Pose2Sim skeletons.py COCO_133 (COCO-WholeBody)
keypoints: [RHip, RKnee, RAnkle, RBigToe, RSmallToe, RHeel, LHip, LKnee, LAnkle, LBigToe,
            LSmallToe, LHeel, Nose, right_eye, left_eye, RShoulder, RElbow, RWrist, RThumb,
            RIndex, RPinky, LShoulder, LElbow, LWrist, LThumb, LIndex, LPinky]
derived:
  mid_hip: [RHip, LHip]
  mid_shoulder: [RShoulder, LShoulder]
  spine: [mid_hip, mid_shoulder]
  head: [Nose, right_eye, left_eye]
  mid_eye: [right_eye, left_eye]
targets:
  Hip: mid_hip
  RHip: RHip
  RKnee: RKnee
  RAnkle: RAnkle
  LHip: LHip
  LKnee: LKnee
  LAnkle: LAnkle
  Spine: spine
  Thorax: mid_shoulder
  Nose: Nose
  Head: head
  LShoulder: LShoulder
  LElbow: LElbow
  LWrist: LWrist
  RShoulder: RShoulder
  RElbow: RElbow
  RWrist: RWrist
  RHeel: RHeel
  RBigToe: RBigToe
  RSmallToe: RSmallToe
  LHeel: LHeel
  LBigToe: LBigToe
  LSmallToe: LSmallToe
anterior: [[mid_eye, Nose], [LHeel, LBigToe], [RHeel, RBigToe]]
default_up_axis: y
default_forward_axis: x
default_units: m
