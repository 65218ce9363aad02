"""Named tree factories: ``create(name, ...)`` like dm_control's ``load(name)``."""
from __future__ import annotations

from typing import Callable

from kinematics.errors import FabricFoldError

_FACTORIES: dict[str, Callable] = {}
_DEFAULT_FABRIC: dict[str, str] = {}


class UnknownTree(FabricFoldError, KeyError):
    def __init__(self, name: str):
        self.name = name
        super().__init__(f"unknown tree {name!r}; known trees: {', '.join(known_trees())}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


def register(name: str, default_fabric: str):
    """Decorator: register a tree factory under ``name``."""

    def deco(factory: Callable) -> Callable:
        _FACTORIES[name] = factory
        _DEFAULT_FABRIC[name] = default_fabric
        return factory

    return deco


def known_trees() -> tuple[str, ...]:
    _load_builtin()
    return tuple(sorted(_FACTORIES))


def default_fabric(name: str) -> str:
    _load_builtin()
    if name not in _DEFAULT_FABRIC:
        raise UnknownTree(name)
    return _DEFAULT_FABRIC[name]


def factory(name: str) -> Callable:
    _load_builtin()
    if name not in _FACTORIES:
        raise UnknownTree(name)
    return _FACTORIES[name]


def _load_builtin() -> None:
    # Imported lazily so that `--help` and name validation stay fast and import-light.
    import trees.builtin  # noqa: F401
