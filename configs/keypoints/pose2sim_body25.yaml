# Pose2Sim's BODY_25 marker set (OpenPose BODY_25), as Pose2Sim writes it in its
# triangulated .trc files: 21 keypoints of Pose2Sim's BODY_25 skeleton (Pose2Sim/skeletons.py,
# nodes with an id, in tree order; the hip centre is named CHip, no eyes or ears). Pelvis =
# CHip, thorax = Neck; no head keypoint but the nose: the head is the nose (the neck's
# flexion follows it; its lateral flexion is then unobserved in practice).
# Frame: OpenSim's ground (Y up), metres, kept in the outputs.
name: pose2sim_body25
description: Pose2Sim BODY_25 markers (.trc, Y up, m; CHip)
source: Pose2Sim skeletons.py BODY_25 (OpenPose BODY_25)
keypoints: [CHip, RHip, RKnee, RAnkle, RBigToe, RSmallToe, RHeel, LHip, LKnee, LAnkle,
            LBigToe, LSmallToe, LHeel, Neck, Nose, RShoulder, RElbow, RWrist, LShoulder,
            LElbow, LWrist]
derived:
  spine: [CHip, Neck]
targets:
  Hip: CHip
  RHip: RHip
  RKnee: RKnee
  RAnkle: RAnkle
  LHip: LHip
  LKnee: LKnee
  LAnkle: LAnkle
  Spine: spine
  Thorax: Neck
  Nose: Nose
  Head: Nose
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
anterior: [[Neck, Nose], [LHeel, LBigToe], [RHeel, RBigToe]]
default_up_axis: y
default_forward_axis: x
default_units: m
