"""Registers the built-in trees (imports each factory module for its @register side effect)."""
from trees.registry import register


@register("fold_tshirt", default_fabric="tshirt")
def fold_tshirt(**kwargs):
    raise NotImplementedError("fold_tshirt tree is not built yet (issue: executive)")


@register("fold_towel", default_fabric="towel")
def fold_towel(**kwargs):
    raise NotImplementedError("fold_towel tree is not built yet (issue: executive)")


@register("unfold", default_fabric="tshirt")
def unfold(**kwargs):
    raise NotImplementedError("unfold tree is not built yet (issue: executive)")
