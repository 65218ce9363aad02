import numpy as np
import pytest

from kinematics.errors import ConfigError

from fakes import flat_towel_uv, flat_tshirt_uv, keypoint_set
from trees.config import TowelFoldConfig, TshirtFoldConfig
from skills.params import FoldParams, PickPlaceParams
from trees.fold_plans import FoldPlanError, picks_onto_cloth, towel_half, tshirt_shoulders_to_waist, tshirt_sleeve

SHIRT = TshirtFoldConfig()


def test_sleeve_goes_onto_the_body_at_its_own_length():
    uv = flat_tshirt_uv()
    p = tshirt_sleeve(keypoint_set("tshirt", uv), "left", SHIRT)
    shoulder, sleeve = np.array(uv["left_shoulder"]), np.array(uv["left_sleeve"])
    assert p.pick_px == uv["left_sleeve"]
    place = np.array(p.place_px)
    assert np.linalg.norm(place - shoulder) == pytest.approx(np.linalg.norm(sleeve - shoulder))
    # Aimed at 0.9 * hem midpoint + 0.1 * left hem corner = (31.2, 40):
    aim = np.array([0.9 * 32 + 0.1 * 24, 40.0])
    d1, d2 = (place - shoulder), (aim - shoulder)
    assert d1[0] * d2[1] - d1[1] * d2[0] == pytest.approx(0, abs=1e-9) and np.dot(d1, d2) > 0
    assert p.arm is None  # the skill picks the arm that reaches better


def test_right_sleeve_is_mirrored():
    uv = flat_tshirt_uv()
    left = tshirt_sleeve(keypoint_set("tshirt", uv), "left", SHIRT)
    right = tshirt_sleeve(keypoint_set("tshirt", uv), "right", SHIRT)
    assert right.place_px[0] == pytest.approx(64 - left.place_px[0])
    assert right.place_px[1] == pytest.approx(left.place_px[1])


def test_shoulders_onto_the_waist():
    uv = flat_tshirt_uv()
    p = tshirt_shoulders_to_waist(keypoint_set("tshirt", uv), SHIRT)
    # Left: hem (24, 40), shoulder (22, 12): pick hem + 0.95 * (-2, -28), place hem + 0.2 * (-2, -28).
    assert p.picks_px[0] == pytest.approx((22.1, 13.4))
    assert p.places_px[0] == pytest.approx((23.6, 34.4))
    assert p.picks_px[1] == pytest.approx((41.9, 13.4))


def test_missing_keypoint_names_it():
    uv = flat_tshirt_uv()
    del uv["left_sleeve"]
    with pytest.raises(FoldPlanError, match="left_sleeve"):
        tshirt_sleeve(keypoint_set("tshirt", uv), "left", SHIRT)
    # The right sleeve step does not need the left sleeve.
    tshirt_sleeve(keypoint_set("tshirt", uv), "right", SHIRT)


def test_towel_longer_side_first():
    uv = flat_towel_uv()  # 40 px wide, 20 px tall
    p = towel_half(keypoint_set("towel", uv), TowelFoldConfig(place_fraction=1.0, orientation="longer_side"))
    assert p.picks_px == ((12.0, 14.0), (12.0, 34.0))  # left edge ...
    assert p.places_px == ((52.0, 14.0), (52.0, 34.0))  # ... onto the right edge
    tall = {"corner1": (20.0, 4.0), "corner2": (40.0, 4.0), "corner3": (40.0, 44.0), "corner4": (20.0, 44.0)}
    q = towel_half(keypoint_set("towel", tall), TowelFoldConfig(place_fraction=0.95, orientation="longer_side"))
    assert q.picks_px == ((20.0, 4.0), (40.0, 4.0))  # top edge onto the bottom edge
    assert q.places_px == (pytest.approx((20.0, 42.0)), pytest.approx((40.0, 42.0)))


def test_towel_across_arms_splits_the_picks_along_u():
    # Wide towel: the textbook fold would pick both left corners; across_arms picks the top two.
    p = towel_half(keypoint_set("towel", flat_towel_uv()), TowelFoldConfig(place_fraction=1.0))
    assert p.picks_px == ((12.0, 14.0), (52.0, 14.0))
    assert p.places_px == ((12.0, 34.0), (52.0, 34.0))
    # Corners whose "left edge" (c1, c4) is the one spread along u: that edge is carried instead.
    skew = {"corner1": (10.0, 20.0), "corner2": (12.0, 4.0), "corner3": (62.0, 4.0), "corner4": (60.0, 20.0)}
    q = towel_half(keypoint_set("towel", skew), TowelFoldConfig(place_fraction=1.0))
    assert q.picks_px == ((10.0, 20.0), (60.0, 20.0))
    assert q.places_px == ((12.0, 4.0), (62.0, 4.0))


def test_towel_corners_carried_by_one_vector():
    """A strip folded back under the bottom-left corner lifts corner4 by 6 px: carried onto their
    own opposite corners the two picks would travel 14 and 20 px and the held edge would turn;
    carried by one vector both travel as far as the longer side (20 px) and the edge lands parallel
    to where it was."""
    cut = {"corner1": (12.0, 14.0), "corner2": (52.0, 14.0), "corner3": (52.0, 34.0), "corner4": (12.0, 28.0)}
    own = towel_half(keypoint_set("towel", cut), TowelFoldConfig(place_fraction=1.0, carry="corners"))
    assert own.places_px == ((12.0, 28.0), (52.0, 34.0))
    assert TowelFoldConfig().carry == "longer"
    longer = towel_half(keypoint_set("towel", cut), TowelFoldConfig(place_fraction=0.5))
    assert longer.picks_px == ((12.0, 14.0), (52.0, 14.0))
    assert longer.places_px == (pytest.approx((12.0, 24.0)), pytest.approx((52.0, 24.0)))
    # Tilted towel: the direction is the mean of the two sides', the length the longer one's.
    tilt = {"corner1": (10.0, 10.0), "corner2": (50.0, 10.0), "corner3": (54.0, 30.0), "corner4": (10.0, 26.0)}
    p = towel_half(keypoint_set("towel", tilt), TowelFoldConfig(place_fraction=1.0))
    step = np.subtract(p.places_px[1], p.picks_px[1])
    assert np.subtract(p.places_px[0], p.picks_px[0]) == pytest.approx(step)
    assert np.linalg.norm(step) == pytest.approx(np.hypot(4.0, 20.0))
    assert step[0] / step[1] == pytest.approx(2.0 / 18.0)
    with pytest.raises(ConfigError, match="carry"):
        TowelFoldConfig(carry="each")


def test_degenerate_towel_corners_refused():
    same = {f"corner{i}": (10.0, 10.0) for i in range(1, 5)}
    with pytest.raises(FoldPlanError, match="degenerate"):
        towel_half(keypoint_set("towel", same), TowelFoldConfig())


def test_later_towel_folds_are_planned_on_the_folded_outline():
    """After the first fold the towel's corners lie stacked on the folded rectangle's bottom edge;
    the second fold must still carry one half of that rectangle onto the other, so it is planned on
    the mask's outline, not on the stacked corner keypoints."""
    from trees.fold_plans import towel_outline_corners, towel_steps

    mask = np.zeros((240, 320), bool)
    mask[100:161, 60:261] = True  # the towel folded top onto bottom: 200 x 60 px
    stacked = keypoint_set("towel", {"corner1": (61.0, 158.0), "corner2": (258.0, 158.0),
                                     "corner3": (259.0, 160.0), "corner4": (60.0, 160.0)})
    outline = towel_outline_corners(mask)
    assert [tuple(np.round(outline.uv(f"corner{i}"))) for i in range(1, 5)] == [(60, 100), (260, 100), (260, 160),
                                                                                  (60, 160)]
    second = towel_steps(TowelFoldConfig())[1].plan(stacked, mask)
    picks, places = np.array(second.picks_px), np.array(second.places_px)
    # across the arms again (each arm on its own end, moving along v): the fold line's two ends
    # carried 95 % of the way onto the stacked corners
    assert sorted(map(tuple, np.round(picks))) == [(60, 100), (260, 100)]
    assert np.allclose(places[:, 1], 100 + 0.95 * 60, atol=1) and np.allclose(places[:, 0], picks[:, 0], atol=1)
    # the detector's stacked corners alone give a fold that moves nothing
    naive = towel_steps(TowelFoldConfig(later_folds_from="keypoints"))[1].plan(stacked, mask)
    assert np.max(np.linalg.norm(np.array(naive.picks_px) - np.array(naive.places_px), axis=1)) < 5
    # the first fold still comes from the keypoints
    first = towel_steps(TowelFoldConfig())[0].plan(keypoint_set("towel", flat_towel_uv()), mask)
    assert set(first.picks_px) <= set(flat_towel_uv().values())


def test_later_folds_from_is_checked():
    from kinematics.errors import ConfigError

    with pytest.raises(ConfigError, match="later_folds_from"):
        TowelFoldConfig(later_folds_from="guess")


def test_a_corner_the_outline_fit_leaves_out_comes_from_the_minimum_area_rectangle(monkeypatch):
    import trees.fold_plans as fp

    mask = np.zeros((240, 320), bool)
    mask[100:161, 60:261] = True
    three = keypoint_set("towel", {"corner1": (60.0, 100.0), "corner3": (260.0, 160.0), "corner4": (60.0, 160.0)})

    class ThreeCorners:
        def detect(self, frame, mask, fabric):
            return three

    monkeypatch.setattr(fp, "HeuristicKeypointDetector", ThreeCorners)
    outline = fp.towel_outline_corners(mask)
    assert [tuple(np.round(outline.uv(f"corner{i}"))) for i in range(1, 5)] == [(60, 100), (260, 100), (260, 160),
                                                                                  (60, 160)]
    fp.towel_steps(TowelFoldConfig())[1].plan(three, mask)  # the second fold plans instead of failing


def _box_mask():
    mask = np.zeros((48, 64), bool)
    mask[10:40, 10:54] = True  # u 10..53, v 10..39
    return mask


def test_picks_off_or_on_the_rim_move_inside_and_carry_their_place_along():
    p = FoldParams(picks_px=((8.0, 22.0), (30.0, 20.0)), places_px=((20.0, 30.0), (40.0, 30.0)))
    out = picks_onto_cloth(p, _box_mask(), inset_px=3.0, radius_px=25.0)
    assert out.picks_px[0] == (12.0, 22.0)  # the nearest pixel 3 px inside the left edge
    assert out.places_px[0] == (24.0, 30.0)
    assert out.picks_px[1] == (30.0, 20.0) and out.places_px[1] == (40.0, 30.0)  # deep enough already


def test_a_pick_far_from_any_cloth_is_left_for_the_skill_to_report():
    p = PickPlaceParams(pick_px=(62.0, 2.0), place_px=(50.0, 20.0), pick2_px=(53.0, 39.0), place2_px=(40.0, 30.0))
    out = picks_onto_cloth(p, _box_mask(), inset_px=2.0, radius_px=5.0)
    assert out.pick_px == (62.0, 2.0) and out.place_px == (50.0, 20.0)
    # The second arm's pick on the box's corner pixel moves in on both axes, its place with it.
    assert out.pick2_px == (52.0, 38.0) and out.place2_px == (39.0, 29.0)
