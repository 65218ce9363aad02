"""Data collection and training for the learned perception parts.

``python -m learning.make_keypoint_dataset`` renders the keypoint dataset from the pybullet world,
``python -m learning.train_keypoints`` trains the keypoint UNet on it, ``python -m
learning.collect_grasps`` collects self-supervised grasp samples by running skills in the dry-run
cell, and ``python -m learning.train_grasp`` fits the grasp value net to them. These drive sim,
skills, trees and the executive's cell, so they sit above all of them; ``perception`` only loads
the weights they write and never imports this package.
"""
