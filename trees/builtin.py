"""Registers the built-in trees: ``unfold``, ``fold_tshirt``, ``fold_towel``.

Every factory has the same keyword signature::

    factory(fabric=None, config=None, leaves=None, perception=None) -> py_trees root behaviour

``leaves`` (trees.deps.SkillLeaves) and ``perception`` (trees.deps.PerceptionKit) default to the
real skills and the geometric perception baselines, imported only when a factory needs them. The
tree still needs ``setup(backend=..., coverage=..., ik=..., planner=..., dual_arm=..., clearance=...)``.
"""
from __future__ import annotations

import numpy as np
import py_trees

from kinematics.errors import ConfigError
from trees.config import TreeConfig, check_fabric
from trees.deps import PerceptionKit, SkillLeaves, default_perception, default_skill_leaves
from trees.episode import InitEpisode, MarkFolded
from trees.fold import build_fold_sequence
from trees.fold_plans import towel_steps, tshirt_steps
from trees.registry import register
from trees.unfold import build_unfold


def _resolve(fabric, config, leaves, perception):
    config = TreeConfig() if config is None else config
    if not isinstance(config, TreeConfig):
        raise ConfigError(f"config must be a trees.config.TreeConfig, got {type(config).__name__}")
    leaves = default_skill_leaves() if leaves is None else leaves
    perception = default_perception() if perception is None else perception
    return check_fabric(fabric), config, leaves, perception


def _fold_tree(name: str, fabric: str, steps, config: TreeConfig, leaves: SkillLeaves,
               perception: PerceptionKit) -> py_trees.behaviour.Behaviour:
    rng = np.random.default_rng(config.seed)
    return py_trees.composites.Sequence(name=name, memory=True, children=[
        InitEpisode(name="init episode"),
        build_unfold(fabric, leaves, perception, config.unfold, rng),
        build_fold_sequence(fabric, steps, leaves, perception, config.unfold, config.recall, config.fold_pick),
        MarkFolded(name="mark folded")])


def _only(tree: str, expected: str, fabric: str | None) -> str:
    fabric = expected if fabric is None else check_fabric(fabric)
    if fabric != expected:
        raise ConfigError(f"tree {tree!r} folds a {expected}, not a {fabric}; use --tree unfold for other fabrics")
    return fabric


@register("fold_tshirt", default_fabric="tshirt")
def fold_tshirt(fabric: str | None = None, config: TreeConfig | None = None, leaves: SkillLeaves | None = None,
                perception: PerceptionKit | None = None) -> py_trees.behaviour.Behaviour:
    fabric, config, leaves, perception = _resolve(_only("fold_tshirt", "tshirt", fabric), config, leaves, perception)
    return _fold_tree("fold_tshirt", fabric, tshirt_steps(config.tshirt_fold), config, leaves, perception)


@register("fold_towel", default_fabric="towel")
def fold_towel(fabric: str | None = None, config: TreeConfig | None = None, leaves: SkillLeaves | None = None,
               perception: PerceptionKit | None = None) -> py_trees.behaviour.Behaviour:
    fabric, config, leaves, perception = _resolve(_only("fold_towel", "towel", fabric), config, leaves, perception)
    return _fold_tree("fold_towel", fabric, towel_steps(config.towel_fold), config, leaves, perception)


@register("unfold", default_fabric="tshirt")
def unfold(fabric: str | None = None, config: TreeConfig | None = None, leaves: SkillLeaves | None = None,
           perception: PerceptionKit | None = None) -> py_trees.behaviour.Behaviour:
    fabric, config, leaves, perception = _resolve("tshirt" if fabric is None else fabric, config, leaves, perception)
    rng = np.random.default_rng(config.seed)
    return py_trees.composites.Sequence(name="unfold_only", memory=True, children=[
        InitEpisode(name="init episode"),
        build_unfold(fabric, leaves, perception, config.unfold, rng)])
