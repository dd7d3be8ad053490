# OpenPose BODY_25 (Cao et al., TPAMI 2019; openpose doc/02_output.md, POSE_BODY_25 map),
# in 3D (OpenPose's 3D reconstruction module or a lifter). BODY_25 has MidHip and Neck
# (= mid-shoulders): pelvis = MidHip, thorax = Neck, spine = their midpoint, head = mean of
# nose, eyes and ears.
# Defaults: a camera frame (x right, y down, z away from the camera), metres, facing the
# camera; a triangulation is in its calibration's units (often mm): pass units accordingly.
name: openpose25
description: OpenPose BODY_25 in 3D (camera frame, Y down, m)
source: OpenPose POSE_BODY_25 body part order
keypoints: [Nose, Neck, RShoulder, RElbow, RWrist, LShoulder, LElbow, LWrist, MidHip, RHip,
            RKnee, RAnkle, LHip, LKnee, LAnkle, REye, LEye, REar, LEar, LBigToe, LSmallToe,
            LHeel, RBigToe, RSmallToe, RHeel]
derived:
  spine: [MidHip, Neck]
  head: [Nose, REye, LEye, REar, LEar]
  mid_ear: [REar, LEar]
targets:
  Hip: MidHip
  RHip: RHip
  RKnee: RKnee
  RAnkle: RAnkle
  LHip: LHip
  LKnee: LKnee
  LAnkle: LAnkle
  Spine: spine
  Thorax: Neck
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
anterior: [[mid_ear, Nose], [LHeel, LBigToe], [RHeel, RBigToe]]
default_up_axis: -y
default_forward_axis: -z
default_units: m
