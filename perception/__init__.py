"""Perception: fabric mask, coverage (Eq. 1), keypoint detectors and grasp policies."""
