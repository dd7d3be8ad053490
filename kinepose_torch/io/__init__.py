"""File formats: keypoint readers and result writers (BVH, OpenSim .mot, CSV, NPZ, URDF)."""
