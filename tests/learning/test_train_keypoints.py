"""A tiny overfit run: the training pipeline must drive the held-out-style error down on what it saw.
It fails if the loss, the target construction, the crop mapping or the decoding is broken."""
import numpy as np
import pytest
import torch

from perception.keypoints.dataset import KeypointSample, labels_from_points, save_frame, write_coco, read_coco
from perception.keypoints.unet import KeypointUNet, UNetConfig
from perception.mask import FabricMasker
from perception.synthetic import overhead_camera, render_flat_frame, towel_outline
from learning.train_keypoints import TrainConfig, evaluate, prepare, train


def test_tiny_overfit_on_rendered_towels(tmp_path):
    torch.set_num_threads(2)
    cam = overhead_camera()
    rng = np.random.default_rng(0)
    samples = []
    for i in range(6):
        t = towel_outline(rng.uniform(0.35, 0.55), rng.uniform(0.3, 0.4)).placed(rng.uniform(0, np.pi),
                                                                                 rng.uniform(-0.05, 0.05, 2))
        frame = render_flat_frame(cam, [t], cloth_rgb=tuple(int(c) for c in rng.integers(120, 255, 3)))
        rgb_f, d_f = save_frame(tmp_path, i, frame)
        pts = {k: np.array([p[0], p[1], 0.004]) for k, p in t.keypoints_m.items()}
        samples.append(KeypointSample(i, "towel", rgb_f, d_f, cam, labels_from_points(cam, frame.depth_m, pts, "towel")))
    write_coco(tmp_path / "train.json", samples)
    cfg = UNetConfig(base_channels=8, levels=2, input_px=48)
    items = prepare(read_coco(tmp_path / "train.json"), tmp_path, cfg, FabricMasker())
    assert len(items) == 6
    torch.manual_seed(0)  # the initial weights must not depend on which tests ran before
    net = KeypointUNet(cfg)
    before = evaluate(net, items, cfg, min_confidence=0.0, min_peak_mass=0.0)
    # fp32 and 80 epochs: with bf16 and 50 epochs one corner stayed unconverged on the CI machine's CPU
    # (mean 13.9 px, median 4.0 px); here 3 seeds x {fp32, bf16} at 80 epochs all land at 2.5-3.6 px
    hist = train(net, items, TrainConfig(epochs=80, batch_size=6, lr=1e-2, bf16=False, seed=0))
    # the shipped weights' peak-mass threshold is tuned for 128 px inputs; this 48 px net's peaks
    # are judged by the visibility head with a looser peak test
    after = evaluate(net, items, cfg, min_peak_mass=0.25)
    # the cross-entropy floor is the target entropy, log(2 pi e sigma^2) = 4.2 for sigma = 2 px
    assert hist[-1] < hist[0] - 2.5
    assert before["mean_px_error"] > 40
    # 1 crop pixel is ~7 image pixels here (48 px over a ~330 px crop)
    assert after["detection_rate"] >= 0.95, (after["detection_rate"], after["n_visible"])
    assert after["mean_px_error"] < 8.0, after


def _channel(fabric, name):
    from perception.keypoints.unet import ALL_KEYPOINTS
    return ALL_KEYPOINTS.index((fabric, name))


def test_make_batch_mirrors_image_and_labels_together(tmp_path):
    from learning.train_keypoints import Prepared, make_batch
    from perception.keypoints.crop import CropTransform
    from perception.keypoints.unet import ALL_KEYPOINTS

    cfg = UNetConfig(base_channels=8, levels=2, input_px=48)
    rgb = np.random.default_rng(0).integers(0, 255, (60, 60, 3), dtype=np.uint8)
    uv = np.full((len(ALL_KEYPOINTS), 2), np.nan)
    uv[_channel("tshirt", "left_sleeve")] = (10.0, 30.0)
    vis = np.zeros(len(ALL_KEYPOINTS), bool)
    vis[_channel("tshirt", "left_sleeve")] = True
    active = np.array([f == "tshirt" for f, _ in ALL_KEYPOINTS])
    height = np.random.default_rng(1).uniform(0, 1, (60, 60)).astype(np.float16)
    item = Prepared(rgb, np.full((60, 60), 255, np.uint8), CropTransform((0.0, 0.0), 1.0, 60), uv, vis, active, "tshirt",
                    height=height)
    x0, uv0, vis0, _, _ = make_batch([item], cfg, np.random.default_rng(5), flip_p=0.0)
    x1, uv1, vis1, _, _ = make_batch([item], cfg, np.random.default_rng(5), flip_p=1.0)
    assert x0.shape[1] == 5 and torch.equal(x1, torch.flip(x0, dims=[3]))  # the height channel too
    left, right = _channel("tshirt", "left_sleeve"), _channel("tshirt", "right_sleeve")
    assert vis1[0, right] and not vis1[0, left]
    assert float(uv1[0, right, 0]) == pytest.approx(47 - float(uv0[0, left, 0]), abs=1e-4)
    assert float(uv1[0, right, 1]) == pytest.approx(float(uv0[0, left, 1]), abs=1e-4)
