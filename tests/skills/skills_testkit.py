"""Shared test scaffolding for the skills tests: an overhead camera and synthetic frames."""
from __future__ import annotations

import numpy as np

from kinematics.camera import PinholeCamera, RGBDFrame

CAM_HEIGHT_M = 1.2


def overhead_camera(height_m: float = CAM_HEIGHT_M) -> PinholeCamera:
    """Straight down over the origin: image right = world +x, image down = world -y."""
    w = np.eye(4)
    w[:3, :3] = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])
    w[:3, 3] = [0, 0, height_m]
    return PinholeCamera(640, 480, 615.0, 615.0, 320.0, 240.0, w)


def flat_frame(cloth_height_m: float = 0.01, mask=None, camera: PinholeCamera | None = None) -> RGBDFrame:
    """Table at z = 0; where ``mask`` is True the surface is ``cloth_height_m`` higher."""
    cam = camera or overhead_camera()
    depth = np.full((cam.height_px, cam.width_px), CAM_HEIGHT_M)
    if mask is not None:
        depth[mask] = CAM_HEIGHT_M - cloth_height_m
    return RGBDFrame(np.zeros((cam.height_px, cam.width_px, 3), np.uint8), depth, cam)


def rect_mask(u0: int, u1: int, v0: int, v1: int) -> np.ndarray:
    m = np.zeros((480, 640), bool)
    m[v0:v1, u0:u1] = True
    return m


# ---- a tiny fake robot for leaf logic (no physics: joints follow the trajectory exactly) ----------
from dataclasses import dataclass  # noqa: E402

from skills.backend import GraspReport  # noqa: E402


@dataclass
class LinearTrajectory:
    """Piecewise-linear joint path through waypoints at a fixed joint speed (test stand-in)."""

    waypoints: list
    speed_rad_s: float = 1.0

    def __post_init__(self):
        self.waypoints = [np.asarray(w, dtype=float) for w in self.waypoints]
        seg = [float(np.max(np.abs(b - a))) / self.speed_rad_s for a, b in zip(self.waypoints, self.waypoints[1:])]
        self._seg = [max(s, 1e-3) for s in seg]
        self.duration_s = float(sum(self._seg))

    def positions_at(self, t_s: float) -> np.ndarray:
        t = min(max(t_s, 0.0), self.duration_s)
        for (a, b), d in zip(zip(self.waypoints, self.waypoints[1:]), self._seg):
            if t <= d:
                return a + (b - a) * (t / d)
            t -= d
        return self.waypoints[-1].copy()


class LinearPlanner:
    def __init__(self):
        self.calls = 0

    def plan_waypoints(self, waypoints, stop_at_waypoints: bool = True):
        # Straight joint segments pass through every waypoint, stopping or not.
        self.calls += 1
        return LinearTrajectory(list(waypoints))


class PassClearance:
    def __init__(self, refuse: bool = False):
        self.refuse = refuse

    def check(self, traj):
        return not self.refuse


class FakeBackend:
    """Kinematic robot: each step moves the joints along the trajectory; grippers catch cloth if
    ``catch[arm]``. The front camera shows a sheet hanging between the tools whose top edge sags
    like a rope of ``rope_length_m`` (taut once the tools are that far apart)."""

    def __init__(self, dual_arm, q0=None, catch=None, rope_length_m: float = 0.45):
        self.dual_arm = dual_arm
        self.q = np.array(dual_arm.q_home_rad if q0 is None else q0, dtype=float)
        self.control_period_s = 1.0 / 30.0
        self.catch = {"left": True, "right": True} if catch is None else dict(catch)
        self.rope_length_m = rope_length_m
        self.t = 0.0
        self._traj, self._t0, self._hold_until = None, 0.0, None
        self.holding = {"left": False, "right": False}
        self.executed = []
        self.log = []  # ("execute"|"hold"|"stop"|"close"|"open"|"capture", detail)

    def joint_positions_rad(self):
        return self.q.copy()

    def execute(self, trajectory):
        assert not self.busy, "execute while busy"
        assert np.max(np.abs(trajectory.positions_at(0.0) - self.q)) < 0.02, "trajectory does not start here"
        self._traj, self._t0 = trajectory, self.t
        self.executed.append(trajectory)
        self.log.append(("execute", trajectory.duration_s))

    def hold(self, duration_s, until_settled=True):
        assert not self.busy
        self._hold_until = self.t + duration_s
        self.log.append(("hold", duration_s))

    def step(self):
        self.t += self.control_period_s
        if self._traj is not None:
            dt = self.t - self._t0
            self.q = np.asarray(self._traj.positions_at(min(dt, self._traj.duration_s)), dtype=float)
            if dt >= self._traj.duration_s:
                self._traj = None
        elif self._hold_until is not None and self.t >= self._hold_until:
            self._hold_until = None
        return self.busy

    @property
    def busy(self):
        return self._traj is not None or self._hold_until is not None

    def stop(self):
        self._traj, self._hold_until = None, None
        self.log.append(("stop", None))

    def close_gripper(self, arm):
        self.holding[arm] = self.catch[arm]
        self.log.append(("close", arm))
        return GraspReport(arm, self.catch[arm], 5 if self.catch[arm] else 0)

    def open_gripper(self, arm):
        self.holding[arm] = False
        self.log.append(("open", arm))

    def is_holding(self, arm):
        return self.holding[arm]

    def camera(self, name="overhead"):
        return front_camera() if name == "front" else overhead_camera()

    def capture(self, camera="overhead"):
        self.log.append(("capture", camera))
        if camera != "front":
            return flat_frame()
        tools = [self.dual_arm.fk(a, self.q[self.dual_arm.arm_slice(a)]).position_m for a in ("left", "right")]
        return hanging_sheet_frame(front_camera(), tools[0], tools[1], self.rope_length_m)

    def time_s(self):
        return self.t


def front_camera() -> PinholeCamera:
    """At (0, -1.4, 0.5) looking along +y: image right = world +x, image down = world -z."""
    w = np.eye(4)
    w[:3, :3] = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    w[:3, 3] = [0, -1.4, 0.5]
    return PinholeCamera(640, 480, 615.0, 615.0, 320.0, 240.0, w)


def rope_sag_m(width_m: float, length_m: float) -> float:
    """Midpoint sag of a parabolic rope of ``length_m`` hung between points ``width_m`` apart."""
    return float(np.sqrt(max(3.0 * length_m * (length_m - width_m) / 8.0, 0.0)))


def hanging_sheet_frame(cam: PinholeCamera, tool_a, tool_b, length_m: float, drop_m: float = 0.35,
                        background_m: float = 3.0) -> RGBDFrame:
    """Depth image of a sheet in the tools' plane: top edge a parabola with the rope's sag."""
    a, b = (np.asarray(tool_a, float), np.asarray(tool_b, float))
    if a[0] > b[0]:
        a, b = b, a
    sag = rope_sag_m(float(np.linalg.norm(b - a)), length_m)
    depth = np.full((cam.height_px, cam.width_px), background_m)
    xs = np.linspace(a[0], b[0], 400)
    s = (xs - a[0]) / max(b[0] - a[0], 1e-9)
    top_z = a[2] + s * (b[2] - a[2]) - 4 * sag * s * (1 - s)
    for x, zt in zip(xs, top_z):
        uv = cam.project(np.array([[x, a[1], zt], [x, a[1], zt - drop_m]]))
        c = int(round(uv[0, 0]))
        r0, r1 = int(round(uv[0, 1])), int(round(uv[1, 1]))
        if 0 <= c < cam.width_px:
            depth[max(r0, 0):max(min(r1, cam.height_px), 0), c] = cam.depth_of(np.array([[x, a[1], zt]]))[0]
    return RGBDFrame(np.zeros((cam.height_px, cam.width_px, 3), np.uint8), depth, cam)
