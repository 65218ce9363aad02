import numpy as np
import pytest

from kinematics.errors import PerceptionError
from skills.taut import SagConfig, measure_sag
from skills_testkit import front_camera, hanging_sheet_frame, rope_sag_m

A, B = np.array([-0.2, 0.0, 0.45]), np.array([0.2, 0.0, 0.45])


@pytest.mark.parametrize("length_m", [0.42, 0.5, 0.6])
def test_measured_sag_matches_the_sheets_top_edge(length_m):
    frame = hanging_sheet_frame(front_camera(), A, B, length_m)
    m = measure_sag(frame, A, B, SagConfig(middle_fraction=0.2))
    assert m.sag_m == pytest.approx(rope_sag_m(0.4, length_m), abs=0.006)
    assert m.columns_with_cloth == m.columns_scanned > 0


def test_a_taut_sheet_has_no_sag_and_order_of_tools_does_not_matter():
    frame = hanging_sheet_frame(front_camera(), A, B, 0.4)
    assert abs(measure_sag(frame, B, A).sag_m) < 0.005


def test_a_surface_within_the_depth_band_is_taken_for_cloth():
    # The documented limit of a depth-only judge: a background 10 cm behind the cloth fills the
    # sag, so the front camera must see nothing but far background behind the fling zone.
    frame = hanging_sheet_frame(front_camera(), A, B, 0.5, background_m=1.5)
    assert measure_sag(frame, A, B).sag_m < 0.01 < rope_sag_m(0.4, 0.5)


def test_no_cloth_between_the_tools_reads_as_infinite_sag():
    cam = front_camera()
    frame = hanging_sheet_frame(cam, A, B, 0.5)
    frame.depth_m[:] = 3.0
    assert measure_sag(frame, A, B).sag_m == float("inf")


def test_tools_out_of_view_or_bad_input_raise():
    frame = hanging_sheet_frame(front_camera(), A, B, 0.5)
    with pytest.raises(PerceptionError, match="view"):
        measure_sag(frame, A + [5, 0, 0], B + [6, 0, 0])
    with pytest.raises(PerceptionError, match="finite"):
        measure_sag(frame, [np.nan, 0, 0], B)
    with pytest.raises(PerceptionError, match="behind"):
        measure_sag(frame, A - [0, 3, 0], B)
