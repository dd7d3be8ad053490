# Pose2Sim's BODY_25B marker set (OpenPose BODY_25B, experimental model), as Pose2Sim writes
# it in its triangulated .trc files: the 21 keypoints of Pose2Sim's BODY_25B skeleton
# (Pose2Sim/skeletons.py, nodes with an id, in tree order). No MidHip: the pelvis is the
# midpoint of the hips. Head is BODY_25B's head top (as H36M's Head).
# Frame: OpenSim's ground (Y up), metres. The fit keeps that ground frame: the .mot and
# .trc outputs are in the input's own axes (forward_axis x maps X onto X).
name: pose2sim_body25b
description: Pose2Sim BODY_25B markers (.trc, Y up, m; no MidHip)
source: Pose2Sim skeletons.py BODY_25B (OpenPose experimental BODY_25B)
keypoints: [RHip, RKnee, RAnkle, RBigToe, RSmallToe, RHeel, LHip, LKnee, LAnkle, LBigToe,
            LSmallToe, LHeel, Neck, Head, Nose, RShoulder, RElbow, RWrist, LShoulder, LElbow,
            LWrist]
derived:
  mid_hip: [RHip, LHip]
  spine: [mid_hip, Neck]
targets:
  Hip: mid_hip
  RHip: RHip
  RKnee: RKnee
  RAnkle: RAnkle
  LHip: LHip
  LKnee: LKnee
  LAnkle: LAnkle
  Spine: spine
  Thorax: Neck
  Nose: Nose
  Head: Head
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
anterior: [[Head, Nose], [LHeel, LBigToe], [RHeel, RBigToe]]
default_up_axis: y
default_forward_axis: x
default_units: m
