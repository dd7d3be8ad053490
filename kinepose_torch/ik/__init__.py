"""Inverse kinematics: the problem built from keypoints, its losses, the analytic
initialisation, the fitter (``KinePose``) and the solvers (``ik.solvers``)."""
