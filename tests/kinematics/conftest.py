import numpy as np
import pytest

from kinematics.dls import DlsIK
from kinematics.dual_arm import DualArm


@pytest.fixture(scope="session")
def dual_arm():
    return DualArm()


@pytest.fixture()
def ik(dual_arm):
    return DlsIK(dual_arm)


@pytest.fixture(scope="session")
def workspace_samples(dual_arm):
    """Factory fixture: ``workspace_samples(n, seed)``."""
    return lambda n, seed: _workspace_samples(dual_arm, n, seed)


def _workspace_samples(dual_arm, n, seed):
    """(arm, q7, tool pose) for random in-limit q whose tool lies over the cloth workspace
    (|x|, |y| <= 0.4 m, 0 <= z <= 0.6 m): reachable by construction."""
    rng = np.random.default_rng(seed)
    lo, hi = dual_arm.q_lower_rad[:7], dual_arm.q_upper_rad[:7]
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    out = []
    while len(out) < n:
        arm = dual_arm.ARMS[len(out) % 2]
        q = rng.uniform(lo, hi)
        pose = dual_arm.fk(arm, q)
        x, y, z = pose.position_m
        if abs(x) <= 0.4 and abs(y) <= 0.4 and 0.0 <= z <= 0.6:
            out.append((arm, q, pose))
    return out
