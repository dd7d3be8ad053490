# SMPL 24 body joints (Loper et al., SIGGRAPH Asia 2015; the kinematic-tree order of the
# SMPL J_regressor, as in AMASS and SMPL-X's first 24 body joints).
# Defaults: AMASS world frame (Z up, metres); AMASS has no fixed facing, so the forward axis
# is left open. SMPL has no nose; its head joint sits at the skull centre, its neck joint at
# the neck base (H36M Thorax). Spine = spine2, which lies within ~3 cm of the pelvis-neck
# midpoint where the chain's SpineUp is.
name: smpl24
description: SMPL 24 joints (AMASS world frame, Z up, m)
source: SMPL J_regressor joint order (pelvis, left_hip, right_hip, spine1, ...)
keypoints: [pelvis, left_hip, right_hip, spine1, left_knee, right_knee, spine2, left_ankle,
            right_ankle, spine3, left_foot, right_foot, neck, left_collar, right_collar, head,
            left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist,
            left_hand, right_hand]
derived: {}
targets:
  Hip: pelvis
  RHip: right_hip
  RKnee: right_knee
  RAnkle: right_ankle
  LHip: left_hip
  LKnee: left_knee
  LAnkle: left_ankle
  Spine: spine2
  Thorax: neck
  Head: head
  LShoulder: left_shoulder
  LElbow: left_elbow
  LWrist: left_wrist
  RShoulder: right_shoulder
  RElbow: right_elbow
  RWrist: right_wrist
anterior: [[left_ankle, left_foot], [right_ankle, right_foot]]
default_up_axis: z
default_forward_axis: null
default_units: m
