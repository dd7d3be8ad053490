# Human3.6M 17-joint order as written by MotionBERT (Zhu et al., ICCV 2023; its
# infer_wild.py saves X3D.npy): camera coordinates, x right, y DOWN, z away from the camera,
# in normalised units (image width mapped to [-1, 1]; the fit is scale-free, so these are
# kept as they are). The subject is assumed to face the camera (forward = -z).
name: motionbert17
description: H36M 17 joints from MotionBERT (camera frame, Y down, normalised)
source: Human3.6M 17-joint subset, MotionBERT order (same as h36m17)
keypoints: [Hip, RHip, RKnee, RAnkle, LHip, LKnee, LAnkle, Spine, Thorax, Nose, Head,
            LShoulder, LElbow, LWrist, RShoulder, RElbow, RWrist]
derived: {}
targets: {Hip: Hip, RHip: RHip, RKnee: RKnee, RAnkle: RAnkle, LHip: LHip, LKnee: LKnee,
          LAnkle: LAnkle, Spine: Spine, Thorax: Thorax, Nose: Nose, Head: Head,
          LShoulder: LShoulder, LElbow: LElbow, LWrist: LWrist, RShoulder: RShoulder,
          RElbow: RElbow, RWrist: RWrist}
anterior: [[Thorax, Nose]]
default_up_axis: -y
default_forward_axis: -z
default_units: normalized
