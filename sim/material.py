"""One cloth material on any mesh resolution: the spring constants pybullet loads for a mesh edge.

``ClothParams`` holds the constants AT THE REFERENCE EDGE, the edge of that garment kind's default
mesh (``sim.garments.default_spec(kind).edge_m``: towel 0.025 m, T-shirt 0.04 m), so the default
meshes load exactly ``ClothParams``' constants. A mesh of edge ``h`` loads each constant times
``(h / h_ref) ** exponent``.

Why these exponents (pybullet 3.2.7's ``btDeformableMassSpringForce``, what ``loadSoftBody(...,
useMassSpring=1)`` builds): every link (mesh edge, and with bending springs every node pair two
links apart, ``generateBendingConstraints(2)``) pulls with ``k * (l - l0)`` along itself - not
``k * (l - l0) / l0`` - plus, with ``springDampingAllDirections=0``, ``c * (dv . d) d`` along it.
Node masses are equal shares of the garment's mass, so a mesh of edge ``h`` has ``~1/h^2`` nodes
per m^2 of ``~h^2`` kg/m^2 each.

- Stretch: a uniform strain ``e`` stretches each edge by ``e * h`` (force ``k * e * h``), and
  ``~1/h`` edges cross a metre of cut, so the tension per metre is ``~k * e`` whatever ``h``:
  exponent 0.
- Damping: a strain rate gives each link ``c * h * de/dt``, again ``~1/h`` links per metre: the
  viscous tension per metre does not depend on ``h``: exponent 0 (so the relaxation time ``c / k``
  is kept too).
- Bending: a bending spring spans ``2h`` across one node; bending the sheet to curvature ``kappa``
  turns that node by ``kappa * h`` and shortens the spring by ``2h (1 - cos(kappa h / 2)) ~
  h^3 kappa^2 / 4``. Its energy ``k_b (h^3 kappa^2 / 4)^2 / 2`` over ``~1/h^2`` springs per m^2
  gives a bending energy density ``~k_b * h^4 * kappa^4``: the same sheet needs ``k_b * h^4``
  constant, exponent -4. (The resistance has no linear term - a flat sheet bends freely at first -
  which is why it falls so steeply with the edge.)

Static checks (``python -m benchmarks.material``, default vs half-edge mesh): a strip hanging from
its top edge stretches alike on both meshes, so exponent 0 holds for stretch. Bending cannot be
checked statically: a strip pushed over a table edge hangs nearly straight down at any stable
bending constant (the springs have no linear bending resistance), so -4 is the derived value, not
a fitted one; the episode comparison (``python -m benchmarks.sim --resolution``) validates it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from kinematics.errors import ConfigError
from sim.garments import default_spec


@dataclass(frozen=True)
class MaterialScaling:
    """Exponents of ``(edge / reference edge)`` applied to ``ClothParams``' spring constants.

    Defaults are the derivation in the module docstring (stretch checked statically, bending not
    measurable statically); ``MaterialScaling.none()`` loads the same per-spring constants on
    every mesh, i.e. a different material per mesh (for comparison)."""

    elastic_exponent: float = 0.0
    damping_exponent: float = 0.0
    bending_exponent: float = -4.0

    def __post_init__(self):
        for n in ("elastic_exponent", "damping_exponent", "bending_exponent"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ConfigError(f"MaterialScaling.{n} must be a finite number, got {v!r}")

    @classmethod
    def none(cls) -> "MaterialScaling":
        return cls(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SpringConstants:
    """What ``loadSoftBody`` gets: ``springElasticStiffness`` (N/m), ``springDampingStiffness``
    (N s/m), ``springBendingStiffness`` (N/m)."""

    elastic_n_per_m: float
    damping_n_s_per_m: float
    bending_n_per_m: float


def _positive_edge(name: str, value) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a positive finite length in metres, got {value!r}")
    return float(value)


def reference_edge_m(kind: str) -> float:
    """The edge at which ``ClothParams`` holds its constants: the default mesh of ``kind``."""
    return float(default_spec(kind).edge_m)


def spring_constants(elastic: float, damping: float, bending: float, edge_m: float, reference_edge_m: float,
                     scaling: MaterialScaling = MaterialScaling()) -> SpringConstants:
    """The constants for a mesh of ``edge_m`` of a material whose constants at ``reference_edge_m``
    are ``elastic``, ``damping``, ``bending``. At the reference edge they come back unchanged
    (bit for bit: no power is taken)."""
    h = _positive_edge("edge_m", edge_m)
    h_ref = _positive_edge("reference_edge_m", reference_edge_m)
    if h == h_ref:
        return SpringConstants(elastic, damping, bending)
    r = h / h_ref
    return SpringConstants(elastic * r ** scaling.elastic_exponent, damping * r ** scaling.damping_exponent,
                           bending * r ** scaling.bending_exponent)
