import numpy as np
import pytest

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, FabricFoldError, PerceptionError
from perception.mask import FabricMasker, MaskConfig, check_mask
from perception.synthetic import overhead_camera, render_flat_frame, towel_outline, tshirt_outline


def _truth(frame):
    # the synthetic renderer paints cloth with one exact colour: that is the ground-truth mask here
    return np.all(frame.rgb == np.array([200, 60, 60], np.uint8), axis=-1)


@pytest.mark.parametrize("method", ["depth", "colour", "depth_or_colour"])
def test_mask_matches_rendered_cloth(method):
    cam = overhead_camera()
    frame = render_flat_frame(cam, [tshirt_outline().placed(0.4, (0.05, -0.03))])
    m = FabricMasker(MaskConfig(method=method)).mask(frame)
    truth = _truth(frame)
    iou = (m & truth).sum() / (m | truth).sum()
    assert iou > 0.99


def test_depth_mask_ignores_cloth_coloured_like_the_table_only_when_colour_used():
    cam = overhead_camera()
    frame = render_flat_frame(cam, [towel_outline()], cloth_rgb=(90, 90, 90))
    assert FabricMasker(MaskConfig(method="depth")).mask(frame).sum() > 10000
    with pytest.raises(PerceptionError, match="empty"):
        FabricMasker(MaskConfig(method="colour")).mask(frame)


def test_depth_noise_below_threshold_is_cleaned():
    cam = overhead_camera()
    frame = render_flat_frame(cam, [towel_outline()], height_m=0.006, depth_noise_m=0.0008,
                              rng=np.random.default_rng(1))
    m = FabricMasker(MaskConfig(method="depth", min_height_m=0.003)).mask(frame)
    truth = _truth(frame)
    assert (m & truth).sum() / (m | truth).sum() > 0.97


def test_workspace_limits_drop_cloth_outside():
    cam = overhead_camera()
    frame = render_flat_frame(cam, [towel_outline(0.2, 0.2).placed(0.0, (0.4, 0.0))])
    with pytest.raises(PerceptionError):
        FabricMasker(MaskConfig(workspace_xy_m=(-0.25, 0.25, -0.25, 0.25))).mask(frame)
    assert FabricMasker(MaskConfig(workspace_xy_m=(-0.25, 0.25, -0.25, 0.25))).mask(frame, allow_empty=True).sum() == 0


def test_high_objects_are_not_cloth():
    cam = overhead_camera()
    frame = render_flat_frame(cam, [towel_outline()], height_m=0.5)  # e.g. an arm or a held cloth
    assert FabricMasker(MaskConfig(max_height_m=0.35)).mask(frame, allow_empty=True).sum() == 0


def test_nan_depth_raises_perception_error():
    cam = overhead_camera()
    frame = render_flat_frame(cam, [towel_outline()])
    depth = frame.depth_m.copy()
    depth[10, 10] = np.nan
    bad = RGBDFrame(rgb=frame.rgb, depth_m=depth, camera=cam)
    with pytest.raises(PerceptionError, match="invalid"):
        FabricMasker().mask(bad)
    # tolerated when configured, and the invalid pixel is not cloth
    m = FabricMasker(MaskConfig(max_invalid_depth_fraction=0.01)).mask(bad)
    assert not m[10, 10]


def test_wrong_shapes_and_types_raise():
    cam = overhead_camera()
    with pytest.raises(PerceptionError):
        RGBDFrame(rgb=np.zeros((10, 10, 3), np.uint8), depth_m=np.ones((480, 640)), camera=cam)
    with pytest.raises(PerceptionError, match="RGBDFrame"):
        FabricMasker().mask(np.zeros((480, 640)))
    with pytest.raises(PerceptionError, match="2-D"):
        check_mask(np.zeros((4, 4, 3), bool))
    with pytest.raises(PerceptionError, match="does not match"):
        check_mask(np.ones((4, 4), bool), shape=(5, 4))
    with pytest.raises(FabricFoldError):
        check_mask(np.zeros((4, 4), float))


def test_bad_config_raises():
    with pytest.raises(ConfigError, match="method"):
        MaskConfig(method="segmentation")
    with pytest.raises(ConfigError):
        MaskConfig(min_height_m=0.5, max_height_m=0.1)
