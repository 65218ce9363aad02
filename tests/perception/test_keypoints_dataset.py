import numpy as np
import pytest

from kinematics.errors import ConfigError, PerceptionError
from perception.keypoints.dataset import (KeypointSample, labels_from_points, read_coco, save_frame, split_by_group,
                                          write_coco)
from perception.synthetic import overhead_camera, render_flat_frame, towel_outline


def _towel_points(outline, z=0.004):
    return {k: np.array([p[0], p[1], z]) for k, p in outline.keypoints_m.items()}


def test_labels_order_towel_corners_and_test_occlusion():
    cam = overhead_camera()
    towel = towel_outline(0.5, 0.4)
    # a second sheet lying on top of the towel's right half, one layer up
    cover = towel_outline(0.2, 0.5).placed(0.0, (0.2, 0.0))
    frame = render_flat_frame(cam, [towel, cover], height_m=0.004)
    labels = labels_from_points(cam, frame.depth_m, _towel_points(towel), "towel")
    assert [l.name for l in labels] == ["corner1", "corner2", "corner3", "corner4"]
    c1 = labels[0].uv_px
    assert c1[0] < 320 and c1[1] < 240  # top-left
    # corners 2 and 3 (right side) are under the cover; 1 and 4 are seen
    assert [l.visibility for l in labels] == [2, 1, 1, 2]


def test_points_outside_the_image_are_unlabelled():
    cam = overhead_camera()
    frame = render_flat_frame(cam, [towel_outline()])
    pts = _towel_points(towel_outline())
    pts["c0"] = np.array([3.0, 0.0, 0.0])
    labels = labels_from_points(cam, frame.depth_m, pts, "towel")
    assert sorted(l.visibility for l in labels) == [0, 2, 2, 2]
    with pytest.raises(ConfigError):
        labels_from_points(cam, frame.depth_m, {"a": np.zeros(3)}, "tshirt")


def test_coco_round_trip_and_grouped_split(tmp_path):
    cam = overhead_camera()
    samples = []
    for i in range(10):
        t = towel_outline().placed(0.1 * i)
        frame = render_flat_frame(cam, [t])
        rgb_f, d_f = save_frame(tmp_path, i, frame)
        labels = labels_from_points(cam, frame.depth_m, _towel_points(t), "towel")
        samples.append(KeypointSample(i, "towel", rgb_f, d_f, cam, labels, group=f"g{i // 2}"))
    write_coco(tmp_path / "all.json", samples)
    back = read_coco(tmp_path / "all.json")
    assert [s.labels for s in back] == [s.labels for s in samples] or all(
        np.allclose(a.uv_px, b.uv_px, atol=1e-3) and a.visibility == b.visibility
        for x, y in zip(back, samples) for a, b in zip(x.labels, y.labels))
    f0 = back[0].load_frame(tmp_path)
    assert np.array_equal(f0.rgb, render_flat_frame(cam, [towel_outline()]).rgb)
    assert np.nanmax(np.abs(f0.depth_m - render_flat_frame(cam, [towel_outline()]).depth_m)) < 1e-4
    train, val = split_by_group(back, 0.2)
    assert len(val) == 2 and len(train) == 8
    assert not {s.group for s in train} & {s.group for s in val}


def test_missing_annotation_file_names_the_generator(tmp_path):
    with pytest.raises(PerceptionError, match="make_keypoint_dataset"):
        read_coco(tmp_path / "train.json")
