# Pose2Sim's HALPE_26 marker set (AlphaPose Halpe-FullBody 26), as Pose2Sim writes it in its
# triangulated .trc files: the 22 keypoints of Pose2Sim's HALPE_26 skeleton (the hip
# centre "Hip" first; Pose2Sim/skeletons.py, nodes with an id, in tree order). Pelvis = Hip.
# Head is Halpe's head top (as H36M's Head).
# Frame: OpenSim's ground (Y up), metres. The fit keeps that ground frame: the .mot and
# .trc outputs are in the input's own axes (forward_axis x maps X onto X).
name: pose2sim_halpe26
description: Pose2Sim HALPE_26 markers (.trc, Y up, m)
source: Pose2Sim skeletons.py HALPE_26 (AlphaPose Halpe-FullBody 26)
keypoints: [Hip, RHip, RKnee, RAnkle, RBigToe, RSmallToe, RHeel, LHip, LKnee, LAnkle, LBigToe,
            LSmallToe, LHeel, Neck, Head, Nose, RShoulder, RElbow, RWrist, LShoulder, LElbow,
            LWrist]
derived:
  spine: [Hip, Neck]
targets:
  Hip: Hip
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
