import pytest

from kinematics.dls import DlsIK
from kinematics.dual_arm import DualArm


@pytest.fixture(scope="session")
def dual_arm():
    return DualArm()


@pytest.fixture(scope="session")
def ik(dual_arm):
    return DlsIK(dual_arm)
