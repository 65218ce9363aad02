import pytest

from kinematics.errors import ConfigError
from skills.config import FlingConfig, FoldConfig, PickDragConfig, PickPlaceConfig
from skills.geometry import GraspGeometryConfig


def test_defaults_are_valid_and_within_gen3_limits():
    f = FlingConfig()
    assert f.min_width_m < f.max_width_m <= 0.8
    assert f.fling_height_m <= 0.7 and f.release_height_m < f.lift_height_m
    PickPlaceConfig(), PickDragConfig(), FoldConfig(), GraspGeometryConfig()


@pytest.mark.parametrize("make", [
    lambda: FlingConfig(min_width_m=0.8),
    lambda: FlingConfig(forward_y_sign=0.5),
    lambda: FlingConfig(swing_forward_m=-0.1),
    lambda: FlingConfig(lay_points_m=((0.05, 0.0),)),
    lambda: FlingConfig(lay_points_m=((0.05,),)),
    lambda: FlingConfig(lay_points_m=((-0.1, 0.3),)),
    lambda: FlingConfig(close_grasp_tilts_rad=(0.3, 1.6)),
    lambda: FlingConfig(close_grasp_tilts_rad=(-0.3,)),
    lambda: FlingConfig(close_grasp_gap_m=0.0),
    lambda: FlingConfig(past_taut_m=-0.01),
    lambda: PickPlaceConfig(lift_height_m=0.0),
    lambda: PickDragConfig(min_drag_distance_m=0.5),
    lambda: FoldConfig(arc_angles_deg=(90.0, 30.0)),
    lambda: GraspGeometryConfig(line_step_px=0),
])
def test_bad_settings_raise_config_error(make):
    with pytest.raises(ConfigError):
        make()
