# Example marker-to-keypoint mapping for motion-capture markers (.c3d / .trc): markers are on
# the skin, not at the joint centres the fit needs, so each keypoint is a `derived` point,
# the mean of the markers around its joint. Copy this file, rename the markers to your lab's
# set, and pass it as `kinepose fit trial.c3d --format my_markers.yaml`.
#
# The set: Plug-in Gait-style names (LASI, RASI, LPSI, RPSI, LKNE, LANK, LSHO, LELB, LWRA,
# LWRB, C7, CLAV, LFHD, ...) plus the medial markers many labs add for joint centres
# (LKNM medial femoral epicondyle, LMED medial malleolus, LELM medial humeral epicondyle)
# and the greater trochanters (LGTR). Joint centres:
#   knee, ankle, elbow, wrist: the midpoint of the lateral and medial markers (exact for
#     markers placed symmetrically on the epicondyles / malleoli / wrist bar);
#   hip: the mean of the ASIS and the greater trochanter of that side: a rough estimate
#     (a few cm from the functional centre). Better: let the lab software compute the hip
#     joint centres (Plug-in Gait writes LHJC/RHJC) and list them here as keypoints instead;
#   shoulder: the acromion marker (LSHO), about 4 cm above the glenohumeral centre;
#   pelvis: the mean of the four pelvis markers; thorax: C7 and the clavicle notch; head: the
#     four head markers.
# C3D files from Vicon / Qualisys are usually Z up in mm (the defaults below); OpenSim .trc
# files are usually Y up: pass `--up-axis y`. The facing direction comes from PSIS -> ASIS.
name: markers_lab
description: Example mocap marker set -> joint centres (Z up, mm; copy and rename)
source: Plug-in Gait-style marker names plus medial markers (see the comment in the file)
keypoints: [LASI, RASI, LPSI, RPSI, LGTR, RGTR, LKNE, LKNM, RKNE, RKNM, LANK, LMED, RANK,
            RMED, C7, CLAV, LSHO, RSHO, LELB, LELM, RELB, RELM, LWRA, LWRB, RWRA, RWRB,
            LFHD, RFHD, LBHD, RBHD]
derived:
  pelvis: [LASI, RASI, LPSI, RPSI]
  LHJC: [LASI, LGTR]
  RHJC: [RASI, RGTR]
  LKJC: [LKNE, LKNM]
  RKJC: [RKNE, RKNM]
  LAJC: [LANK, LMED]
  RAJC: [RANK, RMED]
  thorax: [C7, CLAV]
  spine: [pelvis, thorax]
  LEJC: [LELB, LELM]
  REJC: [RELB, RELM]
  LWJC: [LWRA, LWRB]
  RWJC: [RWRA, RWRB]
  head: [LFHD, RFHD, LBHD, RBHD]
  front_head: [LFHD, RFHD]
  back_head: [LBHD, RBHD]
  back_pelvis: [LPSI, RPSI]
  front_pelvis: [LASI, RASI]
targets:
  Hip: pelvis
  RHip: RHJC
  RKnee: RKJC
  RAnkle: RAJC
  LHip: LHJC
  LKnee: LKJC
  LAnkle: LAJC
  Spine: spine
  Thorax: thorax
  Nose: front_head
  Head: head
  LShoulder: LSHO
  LElbow: LEJC
  LWrist: LWJC
  RShoulder: RSHO
  RElbow: REJC
  RWrist: RWJC
anterior: [[back_pelvis, front_pelvis], [back_head, front_head]]
default_up_axis: z
default_forward_axis: null
default_units: mm
