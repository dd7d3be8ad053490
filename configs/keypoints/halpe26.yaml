# Halpe full-body 26 body keypoints (Fang et al., AlphaPose, TPAMI 2022; Halpe-FullBody
# annotation, first 26 points): COCO 17 + head top, neck, hip centre, big/small toes, heels.
# Pelvis = Hip, thorax = Neck, spine = their midpoint, head = Head (head top, like H36M).
# Defaults: a camera frame (x right, y down, z away from the camera), metres, facing it.
name: halpe26
description: Halpe 26 body keypoints in 3D (camera frame, Y down, m)
source: Halpe-FullBody body keypoint order (AlphaPose halpe26)
keypoints: [Nose, LEye, REye, LEar, REar, LShoulder, RShoulder, LElbow, RElbow, LWrist,
            RWrist, LHip, RHip, LKnee, RKnee, LAnkle, RAnkle, Head, Neck, Hip, LBigToe,
            RBigToe, LSmallToe, RSmallToe, LHeel, RHeel]
derived:
  spine: [Hip, Neck]
  mid_ear: [LEar, REar]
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
anterior: [[mid_ear, Nose], [LHeel, LBigToe], [RHeel, RBigToe]]
default_up_axis: -y
default_forward_axis: -z
default_units: m
