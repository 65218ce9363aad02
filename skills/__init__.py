"""Manipulation skills: pure planners (pixels + depth -> IK -> Ruckig) and the py_trees leaves that run them.

Leaves (``Leaf(name, params_key)``, dependencies through ``tree.setup(backend=..., ik=...,
planner=..., dual_arm=..., clearance=...)``): ``skills.fling.Fling``, ``skills.pick_place.PickPlace``,
``skills.pick_drag.PickDrag``, ``skills.fold.Fold``. Planners, callable without a tree:
``plan_fling``, ``plan_pick_place``, ``plan_pick_drag``, ``plan_fold`` (each
``(MotionPlanner, SkillInputs, config) -> plan with .phases``).

Submodules are imported on use (``from skills.fling import Fling``) so that importing the
package for ``skills.params`` / ``skills.backend`` stays cheap.
"""
