import numpy as np
import pytest

from kinematics.errors import ConfigError, PerceptionError
from perception.coverage import CoverageEstimator, pixel_footprint_m2
from perception.mask import FabricMasker, MaskConfig
from perception.synthetic import overhead_camera, render_flat_frame, towel_outline, tshirt_outline


def test_footprint_of_a_nadir_camera_is_height_over_focal_squared():
    cam = overhead_camera(height_m=1.5, f_px=500.0)
    assert pixel_footprint_m2(cam) == pytest.approx((1.5 / 500.0) ** 2, rel=1e-9)
    assert pixel_footprint_m2(cam, (0.3, -0.2)) == pytest.approx((1.5 / 500.0) ** 2, rel=1e-9)


def test_flat_capture_gives_coverage_one_and_half_cloth_half():
    cam = overhead_camera()
    masker = FabricMasker()
    flat = render_flat_frame(cam, [towel_outline(0.5, 0.4)])
    est = CoverageEstimator.from_flat_capture(flat, masker)
    assert est.coverage(masker.mask(flat)) == pytest.approx(1.0)
    # the same towel folded in half occupies half the pixels
    half = render_flat_frame(cam, [towel_outline(0.25, 0.4).placed(0.0, (0.1, 0.05))])
    assert est.coverage(masker.mask(half)) == pytest.approx(0.5, abs=0.01)


@pytest.mark.parametrize("angle", [0.0, 0.7, 2.0])
def test_flat_area_reference_agrees_with_flat_capture(angle):
    cam = overhead_camera()
    masker = FabricMasker()
    shirt = tshirt_outline().placed(angle, (0.02, 0.04))
    frame = render_flat_frame(cam, [shirt], height_m=0.003)
    by_area = CoverageEstimator.from_flat_area(shirt.area_m2, cam).coverage(masker.mask(frame))
    # a sheet 3 mm up looks (1.2 / 1.197)^2 = 0.5 % bigger, plus edge rasterisation
    assert by_area == pytest.approx(1.0, abs=0.015)


def test_overlapping_layers_count_once():
    cam = overhead_camera()
    masker = FabricMasker()
    est = CoverageEstimator.from_flat_area(2 * 0.3 * 0.3, cam)
    frame = render_flat_frame(cam, [towel_outline(0.3, 0.3), towel_outline(0.3, 0.3).placed(0.0, (0.15, 0.0))])
    # union is 0.45 x 0.3 out of 2 x 0.09 m^2
    assert est.coverage(masker.mask(frame)) == pytest.approx(0.135 / 0.18, abs=0.02)


def test_bad_references_raise():
    cam = overhead_camera()
    with pytest.raises(ConfigError):
        CoverageEstimator.from_flat_area(-1.0, cam)
    with pytest.raises(PerceptionError):
        CoverageEstimator.from_flat_mask(np.zeros((480, 640), bool))
    with pytest.raises(ConfigError):
        CoverageEstimator(0.0)
    with pytest.raises(PerceptionError):
        CoverageEstimator(100.0).coverage(np.zeros(5, bool))


def test_footprint_coverage_removes_the_height_magnification():
    from perception.coverage import FootprintCoverageEstimator

    cam = overhead_camera(height_m=1.2)
    masker = FabricMasker()
    towel = towel_outline(0.4, 0.3)
    # the same towel lifted 10 cm looks (1.2 / 1.1)^2 = 19 % bigger to Eq. 1 ...
    frame = render_flat_frame(cam, [towel], height_m=0.10)
    m = masker.mask(frame)
    assert CoverageEstimator.from_flat_area(towel.area_m2, cam).coverage(m) == pytest.approx(1.19, abs=0.03)
    # ... but covers the same table area
    assert FootprintCoverageEstimator(towel.area_m2).coverage(frame, m) == pytest.approx(1.0, abs=0.02)


def test_footprint_coverage_of_a_tilted_camera():
    from kinematics.camera import PinholeCamera
    from perception.coverage import FootprintCoverageEstimator

    # 20 degrees off nadir about the world x axis
    a = np.deg2rad(20)
    R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]) @ np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)],
                                                                        [0, np.sin(a), np.cos(a)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0.0, -1.2 * np.tan(a), 1.2]
    cam = PinholeCamera(640, 480, 600.0, 600.0, 320.0, 240.0, T)
    towel = towel_outline(0.4, 0.3)
    frame = render_flat_frame(cam, [towel], height_m=0.004)
    m = FabricMasker(MaskConfig(workspace_xy_m=None)).mask(frame)
    assert FootprintCoverageEstimator(towel.area_m2).coverage(frame, m) == pytest.approx(1.0, abs=0.015)
