import numpy as np
import pytest

from kinematics.errors import ConfigError
from learning.collect_grasps import ActionOutcome, CollectConfig, random_index


def test_random_actions_only_pick_valid_view_pixels():
    valid = np.zeros((6, 8, 8), bool)
    valid[4, 2, 5] = valid[1, 7, 0] = True
    rng = np.random.default_rng(0)
    seen = {(i.rotation, i.scale, i.x_px, i.y_px) for i in (random_index(valid, 3, rng) for _ in range(50))}
    # flat view 4 = rotation 1, scale 1; view 1 = rotation 0, scale 1 (rotation-major, 3 scales)
    assert seen == {(1, 1, 5, 2), (0, 1, 0, 7)}
    assert random_index(np.zeros_like(valid), 3, rng) is None


def test_reward_is_the_coverage_change_and_config_is_checked(tmp_path):
    o = ActionOutcome(True, True, "", coverage_before=0.4, coverage_after=0.65, duration_s=3.0)
    assert o.reward == pytest.approx(0.25)
    with pytest.raises(ConfigError):
        CollectConfig(tmp_path, workers=0)
    with pytest.raises(ConfigError):
        CollectConfig(tmp_path, epsilon=1.5)
    with pytest.raises(ConfigError):
        CollectConfig(tmp_path, inits=())
