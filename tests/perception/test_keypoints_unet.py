import numpy as np
import pytest
import torch

from kinematics.errors import MissingWeights, PerceptionError
from kinematics.errors import ConfigError
from perception.keypoints.crop import HEIGHT_SCALE_M, CropTransform, crop_for_mask, crop_input, height_channel
from perception.keypoints.unet import (ALL_KEYPOINTS, KeypointUNet, UNetConfig, UNetKeypointDetector, channels_of,
                                       decode_heatmaps, load_unet, save_unet)
from perception.mask import FabricMasker
from perception.synthetic import overhead_camera, render_flat_frame, tshirt_outline


def test_forward_shapes_and_features():
    cfg = UNetConfig(base_channels=4, levels=3, input_px=64)
    net = KeypointUNet(cfg).eval()
    with torch.no_grad():
        heat, vis = net(torch.zeros(2, 5, 64, 64))
        feats = net.features(torch.zeros(1, 5, 64, 64))
    assert heat.shape == (2, len(ALL_KEYPOINTS), 64, 64) and vis.shape == (2, len(ALL_KEYPOINTS))
    assert feats.shape == (1, 4, 64, 64)
    assert len(channels_of("towel")) == 4 and len(channels_of("tshirt")) == 6
    # under bf16 autocast the backbone runs in bf16 but the heads' logits stay fp32 (sub-pixel decoding)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        heat_b, vis_b = net(torch.rand(1, 5, 64, 64))
        assert net.features(torch.rand(1, 5, 64, 64)).dtype == torch.bfloat16
    assert heat_b.dtype == torch.float32 and vis_b.dtype == torch.float32


def test_input_channels_are_rgb_mask_and_height():
    assert UNetConfig().in_channels == 5 and UNetConfig().uses_height
    assert not UNetConfig(in_channels=4).uses_height
    with pytest.raises(ConfigError, match="in_channels"):
        UNetConfig(in_channels=3)


def test_height_channel_scales_clips_and_zeroes_invalid_depth():
    h = np.array([[np.nan, -0.01, 0.006, 0.018, 0.2]])
    assert np.allclose(height_channel(h), [[0.0, 0.0, 0.006 / HEIGHT_SCALE_M, 0.018 / HEIGHT_SCALE_M, 1.0]])
    assert height_channel(h).dtype == np.float32


@pytest.mark.parametrize("u,v", [(10.0, 20.0), (33.3, 7.6), (50.75, 41.2)])
def test_decoding_recovers_sub_pixel_peaks(u, v):
    ys, xs = np.mgrid[0:64, 0:64]
    logits = -((xs - u) ** 2 + (ys - v) ** 2) / (2 * 1.5 ** 2) * 3.0  # a peaked log-Gaussian
    uv, mass = decode_heatmaps(np.stack([logits, logits * 0.0]))
    assert np.linalg.norm(uv[0] - [u, v]) < 0.05
    assert mass[0] > 0.9 and mass[1] < 0.05  # a flat heatmap has no concentrated peak


def test_crop_round_trip_and_input():
    frame = render_flat_frame(overhead_camera(), [tshirt_outline().placed(0.5)])
    mask = FabricMasker().mask(frame)
    crop = crop_for_mask(mask, 128, 0.08)
    pts = np.array([[300.0, 200.0], [123.4, 321.0]])
    assert np.allclose(crop.to_full(crop.to_crop(pts)), pts)
    x = crop_input(frame.rgb, mask, crop)
    assert x.shape == (4, 128, 128) and x.dtype == np.float32
    # the fifth channel is the height image warped like the others: the cloth stands up, the table not
    height = np.where(mask, 0.5, 0.0).astype(np.float32)
    x5 = crop_input(frame.rgb, mask, crop, height)
    assert x5.shape == (5, 128, 128) and np.allclose(x5[:4], x)
    assert np.allclose(x5[4][x[3] == 1.0], 0.5, atol=1e-3) and np.allclose(x5[4][x[3] == 0.0], 0.0, atol=1e-3)
    # the mask's bounding box fills the crop up to the margin on its longer side
    vs, us = np.nonzero(x[3] > 0.5)
    assert max(np.ptp(us), np.ptp(vs)) == pytest.approx(128 / 1.16, abs=3)
    # a full-image pixel and its crop pixel see the same colour
    u, v = np.round(crop.to_crop([[320.0, 240.0]])[0]).astype(int)
    back = np.round(crop.to_full([[u, v]])[0]).astype(int)
    assert np.allclose(x[:3, v, u] * 255, frame.rgb[back[1], back[0]], atol=40)


def test_jittered_crop_stays_close():
    c = CropTransform((100.0, 50.0), 0.4, 128)
    j = c.jittered(np.random.default_rng(0))
    assert abs(np.log(j.scale / c.scale)) <= 0.06 + 1e-9
    assert np.linalg.norm(j.to_full([[64, 64]]) - c.to_full([[64, 64]])) < 0.08 * 128 / 0.4


def test_missing_weights_names_the_training_command(tmp_path):
    with pytest.raises(MissingWeights, match="python -m learning.train_keypoints"):
        UNetKeypointDetector(tmp_path / "nope.pt")


def test_corrupt_weights_raise_perception_error(tmp_path):
    bad = tmp_path / "bad.pt"
    torch.save({"something": 1}, bad)
    with pytest.raises(PerceptionError, match="checkpoint"):
        load_unet(bad)


def test_save_load_round_trip_and_detect_output(tmp_path):
    cfg = UNetConfig(base_channels=4, levels=2, input_px=32)
    path = save_unet(KeypointUNet(cfg), tmp_path / "w.pt")
    det = UNetKeypointDetector(path, bf16=False)
    frame = render_flat_frame(overhead_camera(), [tshirt_outline()])
    ks = det.detect(frame, FabricMasker().mask(frame), "tshirt")
    assert [k.name for k in ks.keypoints] == ["left_shoulder", "right_shoulder", "left_sleeve",
                                              "right_sleeve", "left_waist", "right_waist"]
    assert all(0.0 <= k.confidence <= 1.0 for k in ks.keypoints)
    with pytest.raises(PerceptionError, match="fabric"):
        det.detect(frame, FabricMasker().mask(frame), "sock")
    with pytest.raises(PerceptionError, match=r"RGB \+ mask \+ height"):
        det.predict_crop(np.zeros((4, 32, 32), np.float32), "tshirt")


def test_rgb_and_mask_weights_still_load_and_run(tmp_path):
    """Weights of a 4-channel net (trained before the height channel) run on RGB + mask."""
    path = save_unet(KeypointUNet(UNetConfig(base_channels=4, levels=2, input_px=32, in_channels=4)), tmp_path / "w.pt")
    det = UNetKeypointDetector(path, bf16=False)
    assert not det.config.uses_height
    frame = render_flat_frame(overhead_camera(), [tshirt_outline()])
    assert len(det.detect(frame, FabricMasker().mask(frame), "tshirt").keypoints) == 6


def test_detector_feeds_the_depth_image_as_height(tmp_path, monkeypatch):
    """The 5-channel detector's fifth channel is the frame's height above the table: lifting the
    table (the same depth image, measured from 1 cm higher) lowers it by 1 cm / HEIGHT_SCALE_M."""
    path = save_unet(KeypointUNet(UNetConfig(base_channels=4, levels=2, input_px=32)), tmp_path / "w.pt")
    frame = render_flat_frame(overhead_camera(), [tshirt_outline()])
    mask = FabricMasker().mask(frame)
    seen = []
    for table_z in (0.0, 0.01):
        det = UNetKeypointDetector(path, bf16=False, table_z_m=table_z)
        real = det.predict_crop
        monkeypatch.setattr(det, "predict_crop", lambda x, fabric=None, real=real: (seen.append(x), real(x, fabric))[1])
        det.detect(frame, mask, "tshirt")
    a, b = seen
    inside = a[3] > 0.99
    assert a.shape == (5, 32, 32) and np.all(a[4][inside] > 0)
    expected = np.clip(a[4][inside] - 0.01 / HEIGHT_SCALE_M, 0, 1)
    assert np.allclose(b[4][inside], expected, atol=1e-4)


def test_learned_alias_loads_weights_for_the_executive(tmp_path):
    from perception.keypoints.learned import LearnedKeypointDetector

    path = save_unet(KeypointUNet(UNetConfig(base_channels=4, levels=2, input_px=32)), tmp_path / "w.pt")
    det = LearnedKeypointDetector.from_weights(path)
    assert det.name == "unet_keypoints" and det.config.input_px == 32
    with pytest.raises(MissingWeights, match="train_keypoints"):
        LearnedKeypointDetector.from_weights(tmp_path / "missing.pt")


def test_mirror_averaging_follows_how_the_weights_were_trained(tmp_path):
    from perception.keypoints.unet import load_unet_checkpoint, trained_with_mirror

    cfg = UNetConfig(base_channels=4, levels=2, input_px=32)
    torch.manual_seed(0)
    net = KeypointUNet(cfg)
    plain = save_unet(net, tmp_path / "plain.pt", {"train_config": {"flip_p": 0.0}})
    mirrored = save_unet(net, tmp_path / "mirrored.pt", {"train_config": {"flip_p": 0.5}})
    assert not trained_with_mirror(load_unet_checkpoint(plain)[1])
    assert trained_with_mirror(load_unet_checkpoint(mirrored)[1])
    assert not UNetKeypointDetector(plain).mirror_average and UNetKeypointDetector(mirrored).mirror_average
    assert UNetKeypointDetector(plain, mirror_average=True).mirror_average
    # The averaged answer differs from the single pass (the untrained net is not mirror-symmetric)
    # and keeps the detector's output contract.
    frame = render_flat_frame(overhead_camera(), [tshirt_outline()])
    mask = FabricMasker().mask(frame)
    a = UNetKeypointDetector(mirrored, bf16=False).detect(frame, mask, "tshirt")
    b = UNetKeypointDetector(plain, bf16=False).detect(frame, mask, "tshirt")
    assert [k.uv_px for k in a.keypoints] != [k.uv_px for k in b.keypoints]
    assert all(0.0 <= k.confidence <= 1.0 for k in a.keypoints)
