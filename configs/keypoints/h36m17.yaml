# Human3.6M 17-joint order, as written by VideoPose3D and MotionBERT.
name: h36m17
keypoints: [Hip, RHip, RKnee, RAnkle, LHip, LKnee, LAnkle, Spine, Thorax, Nose, Head,
            LShoulder, LElbow, LWrist, RShoulder, RElbow, RWrist]
derived: {}
default_up_axis: z
default_units: mm
