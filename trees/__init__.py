"""Behaviour-tree factories (the unfold loop, the fold sequences) and the policy leaves.

    from trees.registry import factory
    root = factory("fold_towel")(fabric=None, config=TreeConfig(), leaves=None, perception=None)
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(backend=..., coverage=..., ik=..., planner=..., dual_arm=..., clearance=...,
               observation_listener=None)

Modules: ``config`` (typed thresholds and fold geometry), ``policy`` (Eq. 3 / Eq. 4), ``observe``
(capture -> mask -> coverage -> keypoints), ``gate`` (coverage > S2 and keypoints), ``grasps``
(candidates, fallback), ``episode`` (budget, failures in a row, action log), ``fold_plans`` (fold
geometry from keypoints), ``unfold`` / ``fold`` (subtrees), ``builtin`` (the registered trees),
``deps`` (injected skill leaves and perception), ``keys`` (blackboard keys).
"""
