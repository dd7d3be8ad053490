# COCO 17 keypoints (Lin et al., ECCV 2014; person_keypoints annotation order), lifted to 3D
# (e.g. by a lifter trained on COCO-ordered data). COCO has no pelvis, spine, thorax or head
# keypoint: pelvis = mid-hips, thorax = mid-shoulders, spine = their midpoint, head = mean of
# the five face points (so it sits lower and further forward than H36M's head-top).
# Defaults: a camera frame (x right, y down, z away from the camera), metres, subject facing
# the camera.
name: coco17
description: COCO 17 keypoints in 3D (camera frame, Y down, m)
source: COCO person_keypoints order (nose, eyes, ears, shoulders, elbows, wrists, hips, knees, ankles)
keypoints: [nose, left_eye, right_eye, left_ear, right_ear, left_shoulder, right_shoulder,
            left_elbow, right_elbow, left_wrist, right_wrist, left_hip, right_hip, left_knee,
            right_knee, left_ankle, right_ankle]
derived:
  mid_hip: [left_hip, right_hip]
  mid_shoulder: [left_shoulder, right_shoulder]
  spine: [mid_hip, mid_shoulder]
  head: [nose, left_eye, right_eye, left_ear, right_ear]
  mid_ear: [left_ear, right_ear]
targets:
  Hip: mid_hip
  RHip: right_hip
  RKnee: right_knee
  RAnkle: right_ankle
  LHip: left_hip
  LKnee: left_knee
  LAnkle: left_ankle
  Spine: spine
  Thorax: mid_shoulder
  Nose: nose
  Head: head
  LShoulder: left_shoulder
  LElbow: left_elbow
  LWrist: left_wrist
  RShoulder: right_shoulder
  RElbow: right_elbow
  RWrist: right_wrist
anterior: [[mid_ear, nose]]
default_up_axis: -y
default_forward_axis: -z
default_units: m
