"""perception.grasping.recentre: a mask the image border cuts, and the carry that brings the cloth
back toward the view centre, on synthetic masks whose hidden part is known."""
import math

import numpy as np
import pytest

from kinematics.errors import ConfigError
from perception.grasping.recentre import RecentreConfig, plan_recentre, view_cut

H, W = 120, 160


def seen(cloth_uv0, size=(70, 50)):
    """The view of a rectangular cloth whose top-left corner lies at ``cloth_uv0`` (may be outside),
    and the whole cloth on a canvas that reaches past the view on every side (offset by W, H)."""
    canvas = np.zeros((3 * H, 3 * W), bool)
    u0, v0 = int(cloth_uv0[0]) + W, int(cloth_uv0[1]) + H
    canvas[v0:v0 + size[1], u0:u0 + size[0]] = True
    return canvas[H:2 * H, W:2 * W].copy(), canvas


def moved(canvas, action):
    """The whole cloth carried by the candidate's place minus its pick."""
    du = int(round(action.width_px * math.cos(action.angle_rad)))
    dv = int(round(action.width_px * math.sin(action.angle_rad)))
    return np.roll(np.roll(canvas, dv, axis=0), du, axis=1)


def carried(canvas, action):
    """The view after that carry."""
    return moved(canvas, action)[H:2 * H, W:2 * W]


def centre_offset(mask):
    vs, us = np.nonzero(mask)
    return math.hypot(us.mean() - (W - 1) / 2, vs.mean() - (H - 1) / 2)


def test_a_centred_mask_is_not_cut_and_a_few_border_pixels_are_not_a_cut():
    mask, _ = seen((45, 35))
    assert view_cut(mask, 8) is None
    mask[0, 50:55] = True  # a thread of the hem on the top row: 5 pixels
    assert view_cut(mask, 8) is None


def test_the_cut_names_each_border_and_its_pixels():
    mask, _ = seen((120, -20))  # past the top and the right border
    cut = view_cut(mask, 8)
    assert cut.sides == ("top", "right") and cut.border_px == (40, 30)
    assert cut.reason == "cut by the top and right image borders (40 and 30 mask px on them)"
    assert view_cut(seen((45, 90))[0], 8).reason == "cut by the bottom image border (70 mask px on it)"


@pytest.mark.parametrize("corner,toward", [((45, -25), (0, 1)), ((45, 95), (0, -1)), ((-30, 35), (1, 0)),
                                           ((120, 35), (-1, 0)), ((120, 95), (-1, -1))])
def test_the_carry_moves_the_cloth_toward_the_centre_and_out_of_the_cut(corner, toward):
    mask, canvas = seen(corner)
    cut = view_cut(mask, 8)
    plan = plan_recentre(mask, cut)
    assert plan.candidates and plan.reason == ""
    du, dv = plan.shift_px
    assert np.sign(du) == toward[0] and np.sign(dv) == toward[1]  # away from the cut borders
    for action in plan.candidates:
        assert action.primitive == "pick_place" and action.source == "recentre"
        for px in (action.center_px, action.pair_px):
            if px is not None:  # the picks lie on the visible cloth, inside its edge
                assert mask[int(px[1]), int(px[0])]
    best = plan.candidates[0]
    assert best.pair_px is not None  # two arms first
    after = carried(canvas, best)
    assert centre_offset(after) < centre_offset(mask) - 5
    hidden_before = canvas.sum() - mask.sum()
    hidden_after = canvas.sum() - after.sum()
    assert hidden_after < hidden_before / 2
    # the leading edge stays inside the opposite border: nothing new is cut
    new = view_cut(after, 8)
    assert new is None or set(new.sides) <= set(cut.sides)


def test_the_picks_lie_on_the_side_the_cloth_moves_toward():
    mask, _ = seen((45, -25))  # cut at the top: it moves down
    plan = plan_recentre(mask, view_cut(mask, 8))
    vs = np.nonzero(mask)[0]
    for action in plan.candidates:
        assert action.center_px[1] > np.quantile(vs, 0.6)  # toward the cloth's bottom (leading) edge


def test_a_cloth_still_cut_after_one_carry_gets_another():
    mask, canvas = seen((45, -45))  # 45 of its 50 rows beyond the top border
    plan = plan_recentre(mask, view_cut(mask, 8))
    canvas = moved(canvas, plan.candidates[0])
    after = canvas[H:2 * H, W:2 * W]
    again = view_cut(after, 8)
    assert again is not None and again.sides == ("top",)
    plan2 = plan_recentre(after, again)
    assert plan2.shift_px[1] > 0
    assert carried(canvas, plan2.candidates[0]).sum() > after.sum()


def test_a_cloth_wider_than_the_view_or_a_sliver_has_no_candidate():
    wide, _ = seen((-10, 35), size=(200, 40))
    cut = view_cut(wide, 8)
    assert cut.sides == ("left", "right")
    plan = plan_recentre(wide, cut)
    assert plan.candidates == () and "spans the view from the left to the right border" in plan.reason
    sliver, _ = seen((45, -48))  # two rows in view
    plan = plan_recentre(sliver, view_cut(sliver, 8))
    assert plan.candidates == () and plan.reason.startswith("no graspable cloth in view")


def test_config_checks():
    with pytest.raises(ConfigError):
        RecentreConfig(max_recentres=0)
    with pytest.raises(ConfigError):
        RecentreConfig(min_shift_fraction=0.5, max_shift_fraction=0.3)
    with pytest.raises(ConfigError):
        RecentreConfig(pick_inset_px=-1)
    with pytest.raises(ConfigError):
        RecentreConfig(lead_band_fraction=0)
