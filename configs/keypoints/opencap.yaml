# OpenCap's video keypoints (Uhlrich et al., PLoS Comput Biol 19 (2023) e1011462): the 20
# OpenPose body and foot keypoints that OpenCap triangulates and writes to its .trc files
# (utils getOpenPoseMarkerNames: Neck, shoulders, elbows, wrists, midHip, hips, knees,
# ankles, big toes, small toes, heels). Pelvis = midHip, thorax = Neck, spine = their
# midpoint. No head keypoint: the chain's neck is then unobserved (neutral).
# Frame: OpenSim's ground (Y up), metres, kept in the outputs.
name: opencap
description: OpenCap video keypoints (.trc, Y up, m; no head)
source: OpenCap (opencap-core utils.getOpenPoseMarkerNames)
keypoints: [Neck, RShoulder, RElbow, RWrist, LShoulder, LElbow, LWrist, midHip, RHip, RKnee,
            RAnkle, LHip, LKnee, LAnkle, LBigToe, LSmallToe, LHeel, RBigToe, RSmallToe, RHeel]
derived:
  spine: [midHip, Neck]
targets:
  Hip: midHip
  RHip: RHip
  RKnee: RKnee
  RAnkle: RAnkle
  LHip: LHip
  LKnee: LKnee
  LAnkle: LAnkle
  Spine: spine
  Thorax: Neck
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
anterior: [[LHeel, LBigToe], [RHeel, RBigToe]]
default_up_axis: y
default_forward_axis: x
default_units: m
