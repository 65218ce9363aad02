import numpy as np
import pytest

from benchmarks.kinematics import workspace_targets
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
    (|x|, |y| <= 0.4 m, 0 <= z <= 0.6 m): reachable by construction. Same sampler as the benchmark."""
    return workspace_targets(dual_arm, n, np.random.default_rng(seed))
