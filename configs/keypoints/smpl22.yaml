# SMPL 22 body joints: the first 22 of SMPL's 24 (no hands), as in HumanML3D's new_joints
# (Guo et al., CVPR 2022) and AMASS SMPL-H body joints.
# Defaults: HumanML3D's processed frame (Y up, metres, the body turned to face +Z at the first
# frame). For raw AMASS joints (Z up) pass up_axis='z'. Mapping as smpl24 (Spine = spine2,
# Thorax = neck, Head = head; no nose).
name: smpl22
description: SMPL 22 body joints (HumanML3D frame, Y up, facing +Z, m)
source: SMPL J_regressor joint order, first 22 (HumanML3D / AMASS)
keypoints: [pelvis, left_hip, right_hip, spine1, left_knee, right_knee, spine2, left_ankle,
            right_ankle, spine3, left_foot, right_foot, neck, left_collar, right_collar, head,
            left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist]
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
default_up_axis: y
default_forward_axis: z
default_units: m
