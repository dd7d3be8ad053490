# MediaPipe BlazePose 33 landmarks (Bazarevsky et al., 2020; mediapipe PoseLandmark enum
# order), as pose_world_landmarks: metres, origin at the centre of the hips, x to the image
# right, y DOWN, z away from the camera (smaller z = closer). Subject assumed facing the
# camera (forward = -z). Pelvis = mid-hips, thorax = mid-shoulders, spine = their midpoint,
# head = mean of the 11 face landmarks (0-10).
name: mediapipe33
description: MediaPipe BlazePose 33 world landmarks (Y down, m)
source: mediapipe.solutions.pose.PoseLandmark order (0 nose ... 32 right_foot_index)
keypoints: [nose, left_eye_inner, left_eye, left_eye_outer, right_eye_inner, right_eye,
            right_eye_outer, left_ear, right_ear, mouth_left, mouth_right, left_shoulder,
            right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist, left_pinky,
            right_pinky, left_index, right_index, left_thumb, right_thumb, left_hip, right_hip,
            left_knee, right_knee, left_ankle, right_ankle, left_heel, right_heel,
            left_foot_index, right_foot_index]
derived:
  mid_hip: [left_hip, right_hip]
  mid_shoulder: [left_shoulder, right_shoulder]
  spine: [mid_hip, mid_shoulder]
  head: [nose, left_eye_inner, left_eye, left_eye_outer, right_eye_inner, right_eye,
         right_eye_outer, left_ear, right_ear, mouth_left, mouth_right]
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
  RHeel: right_heel
  RBigToe: right_foot_index
  LHeel: left_heel
  LBigToe: left_foot_index
anterior: [[mid_ear, nose], [left_heel, left_foot_index], [right_heel, right_foot_index]]
default_up_axis: -y
default_forward_axis: -z
default_units: m
