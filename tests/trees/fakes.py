"""Scripted stand-ins for the backend, the perception objects and the skill leaves.

The fake world holds a coverage and a keypoint set; fake skills change the coverage by a scripted
amount when they succeed, and succeed or fail from a per-skill script. Nothing here is physics:
these fakes exist to test the trees' logic (branches, order, recovery) deterministically.

The camera sees the cloth as a grey box. ``FakeBackend.displace_cloth`` moves it across the table
(and partly out of the image), and only the recentre's pick & place (``trees.recentre``, on its own
parameter key) carries it back, by its place minus its pick: the other skills' effect is the
scripted coverage, and the fake grasp candidates are not placed to move a box.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import py_trees
from py_trees.common import Access, Status

from kinematics.camera import PinholeCamera, RGBDFrame
from perception.grasping.base import GraspAction
from perception.keypoints.base import KEYPOINT_NAMES, Keypoint, KeypointSet
from skills.backend import GraspReport
from skills.errors import FailureCategory
from skills.params import SKILL_RESULT_KEY, PickPlaceParams, SkillResult
from trees.deps import PerceptionKit, SkillLeaves
from trees.keys import RECENTRE_PARAMS_KEY

W, H = 64, 48
CLOTH_BOX_PX = (10, 10, 54, 40)  # (u0, v0, u1, v1) of the grey box the camera sees, before any move


def overhead_camera(height_m: float = 1.0, f_px: float = 50.0) -> PinholeCamera:
    # Looking straight down: camera x = world x, camera y = world -y, camera z = world -z.
    m = np.eye(4)
    m[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    m[2, 3] = height_m
    return PinholeCamera(W, H, f_px, f_px, W / 2, H / 2, m)


def keypoint_set(fabric: str, uv: dict[str, tuple[float, float]]) -> KeypointSet:
    """Keypoints at the given pixels are detected; the fabric's others are not."""
    return KeypointSet(fabric, tuple(Keypoint(n, uv.get(n, (0.0, 0.0)), 1.0 if n in uv else 0.0, n in uv)
                                     for n in KEYPOINT_NAMES[fabric]))


def flat_tshirt_uv() -> dict[str, tuple[float, float]]:
    return {"left_shoulder": (22.0, 12.0), "right_shoulder": (42.0, 12.0), "left_sleeve": (8.0, 22.0),
            "right_sleeve": (56.0, 22.0), "left_waist": (24.0, 40.0), "right_waist": (40.0, 40.0)}


def flat_towel_uv() -> dict[str, tuple[float, float]]:
    return {"corner1": (12.0, 14.0), "corner2": (52.0, 14.0), "corner3": (52.0, 34.0), "corner4": (12.0, 34.0)}


@dataclass
class FakeWorld:
    """The scripted state shared by the fake backend, perception and skills."""

    fabric: str = "tshirt"
    coverage: float = 0.3
    uv: dict = field(default_factory=flat_tshirt_uv)
    # Coverage added by one successful run of each skill.
    gain: dict = field(default_factory=lambda: {"fling": 0.25, "pick_place": 0.05, "pick_drag": 0.05, "fold": -0.2})
    # Per-skill queue of outcomes: True = success, or a failure reason string; empty = success.
    # A reason starting with "refused" fails at once without moving (like a refused plan).
    outcomes: dict = field(default_factory=dict)
    ticks_per_skill: int = 3
    time_s: float = 0.0
    calls: list = field(default_factory=list)  # (leaf name, skill, params) in execution order
    terminated: list = field(default_factory=list)  # leaf names terminated with INVALID mid-run
    captures: int = 0
    cloth_offset_px: list = field(default_factory=lambda: [0.0, 0.0])  # (du, dv) the box has moved

    def carry(self, params) -> None:
        """A pick & place carries the cloth box by its place minus its pick (each arm's the same)."""
        if isinstance(params, PickPlaceParams):
            self.cloth_offset_px[0] += params.place_px[0] - params.pick_px[0]
            self.cloth_offset_px[1] += params.place_px[1] - params.pick_px[1]

    def script(self, skill: str, *outcomes) -> None:
        self.outcomes.setdefault(skill, deque()).extend(outcomes)

    def next_outcome(self, skill: str):
        q = self.outcomes.get(skill)
        return q.popleft() if q else True

    def peek_outcome(self, skill: str):
        q = self.outcomes.get(skill)
        return q[0] if q else True


class FakeBackend:
    control_period_s = 0.01

    def __init__(self, world: FakeWorld):
        self.world = world
        self.camera_model = overhead_camera()
        self.stopped = 0
        self.opened: list[str] = []
        self._busy = False

    def joint_positions_rad(self):
        return np.zeros(14)

    def execute(self, trajectory) -> None:
        self._busy = True

    def hold(self, duration_s: float, until_settled: bool = True) -> None:
        self._busy = True

    def step(self) -> bool:
        self.world.time_s += self.control_period_s
        return self._busy

    @property
    def busy(self) -> bool:
        return self._busy

    def stop(self) -> None:
        self._busy = False
        self.stopped += 1

    def close_gripper(self, arm: str) -> GraspReport:
        return GraspReport(arm, True, 10)

    def open_gripper(self, arm: str) -> None:
        self.opened.append(arm)

    def is_holding(self, arm: str) -> bool:
        return False

    def capture(self, camera: str = "overhead") -> RGBDFrame:
        self.world.captures += 1
        rgb = np.zeros((H, W, 3), np.uint8)
        du, dv = (int(round(x)) for x in self.world.cloth_offset_px)
        u0, v0, u1, v1 = CLOTH_BOX_PX
        rgb[max(v0 + dv, 0):max(v1 + dv, 0), max(u0 + du, 0):max(u1 + du, 0)] = 200  # clipped by the image
        return RGBDFrame(rgb=rgb, depth_m=np.ones((H, W)), camera=self.camera_model, time_s=self.world.time_s)

    def displace_cloth(self, dx_m: float, dy_m: float) -> None:
        """Slide the cloth across the table by (dx, dy) metres (world frame)."""
        a, b = self.camera_model.project([[0.0, 0.0, 0.0], [dx_m, dy_m, 0.0]])
        self.world.cloth_offset_px[0] += float(b[0] - a[0])
        self.world.cloth_offset_px[1] += float(b[1] - a[1])

    def camera(self, name: str = "overhead") -> PinholeCamera:
        return self.camera_model

    def time_s(self) -> float:
        return self.world.time_s


class FakeMasker:
    name = "fake_masker"

    def mask(self, frame: RGBDFrame) -> np.ndarray:
        return frame.rgb[..., 0] > 0


class FakeCoverage:
    def __init__(self, world: FakeWorld):
        self.world = world

    def coverage(self, mask) -> float:
        return self.world.coverage


class FakeDetector:
    name = "fake_detector"

    def __init__(self, world: FakeWorld):
        self.world = world

    def detect(self, frame, mask, fabric):
        return keypoint_set(fabric, self.world.uv)


class FakeGraspPolicy:
    """``n`` candidates per primitive, best first, at distinct centres (so tests can tell them apart)."""

    name = "fake_grasps"

    def __init__(self, n: int = 5, empty_for: tuple[str, ...] = ()):
        self.n = n
        self.empty_for = empty_for
        self.asked: list[str] = []

    def candidates(self, frame, mask, primitive, keypoints=None, k=5):
        self.asked.append(primitive)
        if primitive in self.empty_for:
            return []
        return [GraspAction(primitive, (10.0 + i, 20.0), 0.0, 20.0, 0.0, value=1.0 - 0.1 * i)
                for i in range(min(self.n, k))]


class FakeSkill(py_trees.behaviour.Behaviour):
    """Runs ``ticks_per_skill`` ticks (advancing the fake clock), then writes a scripted SkillResult."""

    skill = "skill"

    def __init__(self, name: str, params_key: str, world: FakeWorld):
        super().__init__(name=name)
        self.params_key = params_key
        self.world = world
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(params_key, access=Access.READ)
        self.bb.register_key(SKILL_RESULT_KEY, access=Access.WRITE)
        self.backend = None
        self._ticks = 0
        self._start = 0.0

    def setup(self, **kwargs) -> None:
        self.backend = kwargs["backend"]

    def initialise(self) -> None:
        self._ticks = 0
        self._start = self.world.time_s
        self.world.calls.append((self.name, self.skill, self.bb.get(self.params_key)))

    def update(self) -> Status:
        refused = str(self.world.peek_outcome(self.skill)).startswith("refused")
        if not refused:
            self.backend.step()
        self._ticks += 1
        if self._ticks < self.world.ticks_per_skill and not refused:
            return Status.RUNNING
        outcome = self.world.next_outcome(self.skill)
        ok = outcome is True
        if ok:
            self.world.coverage = max(0.0, self.world.coverage + self.world.gain.get(self.skill, 0.0))
            if self.params_key == RECENTRE_PARAMS_KEY:
                self.world.carry(self.bb.get(self.params_key))
        reason = "" if ok else str(outcome)
        # a scripted reason reads like a real skill's: its category's words first
        category = FailureCategory.NONE if ok else next(
            (c for c in FailureCategory if c.value and reason.startswith(c.value + ":")), FailureCategory.SKILL)
        self.bb.set(SKILL_RESULT_KEY, SkillResult(self.skill, ok, reason, self.world.time_s - self._start, ok,
                                                  category))
        return Status.SUCCESS if ok else Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.status == Status.RUNNING:
            self.world.terminated.append(self.name)
            if self.backend is not None:
                self.backend.stop()
                for arm in ("left", "right"):
                    self.backend.open_gripper(arm)


def fake_leaves(world: FakeWorld) -> SkillLeaves:
    def make(skill):
        def factory(name, params_key):
            leaf = type(f"Fake_{skill}", (FakeSkill,), {"skill": skill})(name, params_key, world)
            return leaf
        return factory

    return SkillLeaves(fling=make("fling"), pick_place=make("pick_place"), pick_drag=make("pick_drag"),
                       fold=make("fold"))


def fake_perception(world: FakeWorld, policy: FakeGraspPolicy | None = None) -> PerceptionKit:
    return PerceptionKit(masker=FakeMasker(), detector=FakeDetector(world), grasp_policy=policy or FakeGraspPolicy())


def setup_kwargs(world: FakeWorld, backend: FakeBackend | None = None) -> dict:
    return {"backend": backend or FakeBackend(world), "coverage": FakeCoverage(world)}


def run_tree(root, world: FakeWorld, max_ticks: int = 2000, backend: FakeBackend | None = None):
    """Sets the tree up on the fakes and ticks it to a terminal status (or ``max_ticks``)."""
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=5, **setup_kwargs(world, backend))
    for _ in range(max_ticks):
        tree.tick()
        if root.status in (Status.SUCCESS, Status.FAILURE):
            break
    return tree
