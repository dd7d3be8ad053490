"""Evaluation: the paper's metrics (MPJAS, swing/twist, ROM checks) and its synthetic protocol."""
