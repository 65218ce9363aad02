"""Manipulation skills: pure planners (pixels + depth -> IK -> Ruckig) and the py_trees leaves that run them."""
