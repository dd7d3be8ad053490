# Pose2Sim's BLAZEPOSE marker set (MediaPipe BlazePose), as Pose2Sim writes it in its
# triangulated .trc files: the 25 keypoints of Pose2Sim's BLAZEPOSE skeleton
# (Pose2Sim/skeletons.py, nodes with an id, in tree order; MediaPipe's names). Pelvis =
# mid-hips, thorax = mid-shoulders, spine = their midpoint, head = mean of nose and eyes.
# Feet: heel and foot_index (the big toe's tip); no small toe, so the subtalar angle rests
# on the ankle-to-heel direction alone.
# Frame: OpenSim's ground (Y up), metres, kept in the outputs.
name: pose2sim_blazepose
description: Pose2Sim BLAZEPOSE markers (.trc, Y up, m)
source: Pose2Sim skeletons.py BLAZEPOSE (MediaPipe PoseLandmark names)
keypoints: [right_hip, right_knee, right_ankle, right_heel, right_foot_index, left_hip,
            left_knee, left_ankle, left_heel, left_foot_index, nose, right_eye, left_eye,
            right_shoulder, right_elbow, right_wrist, right_pinky, right_index, right_thumb,
            left_shoulder, left_elbow, left_wrist, left_pinky, left_index, left_thumb]
derived:
  mid_hip: [right_hip, left_hip]
  mid_shoulder: [right_shoulder, left_shoulder]
  spine: [mid_hip, mid_shoulder]
  head: [nose, right_eye, left_eye]
  mid_eye: [right_eye, left_eye]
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
anterior: [[mid_eye, nose], [left_heel, left_foot_index], [right_heel, right_foot_index]]
default_up_axis: y
default_forward_axis: x
default_units: m
