"""Keypoint formats (layouts of lifters' outputs), frames of reference and subject scaling."""
