# Human3.6M 17-joint order, as written by VideoPose3D (Pavllo et al., CVPR 2019,
# common/h36m_dataset.py: the 17 of the 32 H36M joints kept) and MotionBERT (Zhu et al.,
# ICCV 2023). This is the canonical layout every other format maps onto.
# Defaults: the VideoPose3D world-frame sample (Z up, millimetres). MotionBERT's output is a
# camera frame (Y down, normalised units): use the format `motionbert17` for those defaults.
name: h36m17
description: Human3.6M 17 joints (VideoPose3D world frame, Z up, mm)
source: Human3.6M 17-joint subset, VideoPose3D / MotionBERT order
keypoints: [Hip, RHip, RKnee, RAnkle, LHip, LKnee, LAnkle, Spine, Thorax, Nose, Head,
            LShoulder, LElbow, LWrist, RShoulder, RElbow, RWrist]
derived: {}
targets: {Hip: Hip, RHip: RHip, RKnee: RKnee, RAnkle: RAnkle, LHip: LHip, LKnee: LKnee,
          LAnkle: LAnkle, Spine: Spine, Thorax: Thorax, Nose: Nose, Head: Head,
          LShoulder: LShoulder, LElbow: LElbow, LWrist: LWrist, RShoulder: RShoulder,
          RElbow: RElbow, RWrist: RWrist}
anterior: [[Thorax, Nose]]
default_up_axis: z
default_forward_axis: null
default_units: mm
