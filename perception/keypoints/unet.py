"""The learned keypoint detector: a small UNet with one heatmap and one visibility logit per keypoint.

One net serves both fabrics: its outputs are the towel's 4 and the T-shirt's 6 keypoints
(``ALL_KEYPOINTS``); ``detect`` reads the channels of the fabric asked for. Input: the crop around
the fabric mask (``crop.py``) as RGB + mask + height above the table (the paper's network takes the
RGB and the depth image) at ``input_px``; weights trained without the height channel
(``in_channels=4``) still load and run on RGB + mask. Heatmaps are decoded with the argmax
refined by a soft-argmax over the window around it (sub-pixel: 1 crop pixel is 2.5-4 image pixels),
then mapped back to the 640 x 480 image. Visibility comes from a small head on the bottleneck, so
"keypoint not detected" is a real answer.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, MissingWeights, PerceptionError
from perception.keypoints.assign import canonical_towel_order, decode_distinct, decode_peaks, heatmap_probabilities
from perception.keypoints.base import Keypoint, KeypointSet
from perception.keypoints.channels import ALL_KEYPOINTS, channels_of  # noqa: F401 (the channel layout, re-exported)
from perception.keypoints.crop import crop_for_mask, crop_input, height_channel
from perception.keypoints.mirror import MIRROR_AVERAGED, mirrored_average
from perception.mask import HeightMapper, MaskConfig, check_mask

DEFAULT_WEIGHTS = Path(__file__).resolve().parent.parent / "weights" / "keypoints_unet.pt"
TRAIN_COMMAND = "python -m learning.train_keypoints"


@dataclass(frozen=True)
class UNetConfig:
    base_channels: int = 16
    levels: int = 4  # down/up levels (the bottleneck is input_px / 2**levels)
    in_channels: int = 5  # RGB + mask + height above the table; 4: RGB + mask (older weights)
    input_px: int = 128
    margin_frac: float = 0.08  # crop margin around the mask's bounding box

    def __post_init__(self):
        if self.base_channels < 2 or not 1 <= self.levels <= 6:
            raise ConfigError(f"need base_channels >= 2 and 1 <= levels <= 6, got {self.base_channels}, {self.levels}")
        if self.in_channels not in (4, 5):
            raise ConfigError(f"in_channels must be 4 (RGB + mask) or 5 (RGB + mask + height), got {self.in_channels}")
        if self.input_px % (2 ** self.levels):
            raise ConfigError(f"input_px={self.input_px} must be divisible by 2**levels={2 ** self.levels}")

    @property
    def uses_height(self) -> bool:
        return self.in_channels == 5

    @property
    def n_keypoints(self) -> int:
        return len(ALL_KEYPOINTS)


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class KeypointUNet(nn.Module):
    """``forward(x)`` -> (heatmap logits (B, K, S, S), visibility logits (B, K)).
    ``features(x)`` exposes the decoder's last feature map for other heads (the grasp value net)."""

    def __init__(self, config: UNetConfig | None = None):
        super().__init__()
        self.config = cfg = config or UNetConfig()
        ch = [cfg.base_channels * 2 ** i for i in range(cfg.levels + 1)]
        self.down = nn.ModuleList([_block(cfg.in_channels, ch[0])] + [_block(ch[i], ch[i + 1]) for i in range(cfg.levels)])
        self.up = nn.ModuleList([nn.ConvTranspose2d(ch[i + 1], ch[i], 2, stride=2) for i in reversed(range(cfg.levels))])
        self.dec = nn.ModuleList([_block(2 * ch[i], ch[i]) for i in reversed(range(cfg.levels))])
        self.heat = nn.Conv2d(ch[0], cfg.n_keypoints, 1)
        self.vis = nn.Sequential(nn.Linear(ch[-1], 64), nn.ReLU(inplace=True), nn.Linear(64, cfg.n_keypoints))

    def _encode(self, x):
        skips = []
        for i, blk in enumerate(self.down):
            x = blk(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        return x, skips

    def _decode(self, x, skips):
        for up, dec, skip in zip(self.up, self.dec, reversed(skips[:-1])):
            x = dec(torch.cat([up(x), skip], dim=1))
        return x

    def features(self, x: torch.Tensor) -> torch.Tensor:
        bottleneck, skips = self._encode(x)
        return self._decode(bottleneck, skips)

    def forward(self, x: torch.Tensor):
        bottleneck, skips = self._encode(x)
        feats = self._decode(bottleneck, skips)
        # The heads run in fp32 even under bf16 autocast: bf16 logits of magnitude ~20 are rounded
        # to 1/8, which coarsens the soft-argmax weights the sub-pixel decoding uses (a measurable
        # share of the held-out error), and the heads cost ~nothing.
        with torch.autocast(x.device.type, enabled=False):
            return self.heat(feats.float()), self.vis(bottleneck.float().mean(dim=(2, 3)))


def decode_heatmaps(logits: torch.Tensor | np.ndarray, window: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(K, S, S) logits -> ((K, 2) sub-pixel (u, v) in heatmap pixels, (K,) peak softmax mass).

    The argmax is refined by the probability-weighted mean over the (2*window+1)^2 neighbourhood;
    the peak mass (probability within that window) says how concentrated the heatmap is."""
    t = torch.as_tensor(logits, dtype=torch.float32)
    if t.ndim != 3:
        raise PerceptionError(f"heatmap logits must be (K, H, W), got {tuple(t.shape)}")
    return decode_peaks(heatmap_probabilities(t), window)


# The peak mass of a perfect prediction (the sigma = 2 px training target) in the 5 x 5 window.
PERFECT_PEAK_MASS = 0.62
# Chosen on the training split, never the validation split: below it the heatmap is too diffuse
# for its peak to be trusted.
DEFAULT_MIN_PEAK_MASS = 0.4


def keypoint_decision(vis_prob: np.ndarray, peak_mass: np.ndarray, min_confidence: float = 0.5,
                      min_peak_mass: float = DEFAULT_MIN_PEAK_MASS) -> tuple[np.ndarray, np.ndarray]:
    """(confidence, detected) from the visibility head and the heatmap's peak concentration.
    A keypoint is detected when the visibility head says so and its heatmap has a clear peak."""
    conf = np.minimum(vis_prob, np.clip(peak_mass / PERFECT_PEAK_MASS, 0.0, 1.0))
    return conf, (vis_prob >= min_confidence) & (peak_mass >= min_peak_mass)


def load_unet_checkpoint(weights_path: Path) -> tuple[KeypointUNet, dict]:
    """The net (in eval mode) and the record it was saved with (``save_unet``'s ``meta``)."""
    path = Path(weights_path)
    if not path.is_file():
        raise MissingWeights(f"keypoint UNet weights not found at {path}; train them with `{TRAIN_COMMAND}` "
                             f"(after `python -m learning.make_keypoint_dataset`)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        net = KeypointUNet(UNetConfig(**ckpt["config"]))
        net.load_state_dict(ckpt["state_dict"])
        meta = dict(ckpt.get("meta") or {})
    except (KeyError, RuntimeError, TypeError, ValueError, AttributeError) as e:
        raise PerceptionError(f"{path} is not a keypoint UNet checkpoint this code can load: {e}") from e
    return net.eval(), meta


def load_unet(weights_path: Path) -> KeypointUNet:
    return load_unet_checkpoint(weights_path)[0]


def trained_with_mirror(meta: dict) -> bool:
    """Whether a checkpoint's record says its training used the mirror augmentation (``flip_p`` > 0);
    only such a net has learned mirror images, so only its answers are averaged with them."""
    return float((meta.get("train_config") or {}).get("flip_p", 0.0)) > 0.0


def save_unet(net: KeypointUNet, path: Path, meta: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"config": asdict(net.config), "state_dict": net.state_dict(), "meta": meta or {}}, path)
    return path


class UNetKeypointDetector:
    """``KeypointDetector`` backed by ``KeypointUNet`` weights (see ``perception/weights/README.md``)."""

    name = "unet_keypoints"

    def __init__(self, weights_path: Path | str = DEFAULT_WEIGHTS, min_confidence: float = 0.5,
                 bf16: bool = True, threads: int | None = None, net: KeypointUNet | None = None,
                 min_peak_mass: float = DEFAULT_MIN_PEAK_MASS, mirror_average: bool | None = None,
                 table_z_m: float = MaskConfig.table_z_m):
        """``table_z_m``: the table top's world z, from which the height channel is measured.
        ``mirror_average``: also run the crop's mirror image and average the two
        (``keypoints.mirror``); None = when the weights were trained with mirrored images
        (``trained_with_mirror``; a ``net`` given directly: no)."""
        if net is not None:
            self.net, meta = net.eval(), {}
        else:
            self.net, meta = load_unet_checkpoint(Path(weights_path))
        if mirror_average is None:
            mirror_average = trained_with_mirror(meta)
        self.net = self.net.to(memory_format=torch.channels_last)  # the layout oneDNN's bf16 kernels want
        self.config = self.net.config
        self.min_confidence = float(min_confidence)
        self.min_peak_mass = float(min_peak_mass)
        self.bf16 = bool(bf16)
        self.mirror_average = bool(mirror_average)
        self.table_z_m = float(table_z_m)
        self._heights = HeightMapper()
        if threads is not None:
            torch.set_num_threads(int(threads))

    @torch.no_grad()
    def predict_crop(self, x: np.ndarray, fabric: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, S, S) input (``crop_input``) -> (K, 2) crop-pixel uv, (K,) visibility probability, (K,) peak mass.
        With ``fabric``, no two of its keypoints are decoded onto one place and, with
        ``mirror_average``, the crop's mirror image is averaged in."""
        if x.ndim != 3 or x.shape[0] != self.config.in_channels:
            raise PerceptionError(f"the keypoint UNet takes ({self.config.in_channels}, S, S) crops "
                                  f"({'RGB + mask + height' if self.config.uses_height else 'RGB + mask'}), "
                                  f"got {tuple(x.shape)}")
        t = torch.from_numpy(np.ascontiguousarray(x))[None]
        mirrored = self.mirror_average and fabric in MIRROR_AVERAGED
        if mirrored:
            t = torch.cat([t, torch.flip(t, dims=[3])])
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            heat, vis = self.net(t.contiguous(memory_format=torch.channels_last))
        if mirrored:
            heat, vis = mirrored_average(heat[:1], vis[:1], heat[1:], vis[1:], [fabric])
        channels = None if fabric is None else channels_of(fabric)
        if channels is None:
            uv, mass = decode_heatmaps(heat[0].float())
        else:
            uv, mass = decode_distinct(heat[0].float(), channels)
        return uv, torch.sigmoid(vis[0].float()).numpy(), mass

    def detect(self, frame: RGBDFrame, mask: np.ndarray, fabric: str) -> KeypointSet:
        chans = channels_of(fabric)
        if not isinstance(frame, RGBDFrame):
            raise PerceptionError(f"expected an RGBDFrame, got {type(frame).__name__}")
        m = check_mask(mask, shape=frame.depth_m.shape, min_pixels=20)
        crop = crop_for_mask(m, self.config.input_px, self.config.margin_frac)
        height = height_channel(self._heights.height_m(frame, self.table_z_m)) if self.config.uses_height else None
        uv_c, vis_prob, mass = self.predict_crop(crop_input(frame.rgb, m, crop, height), fabric)
        uv = crop.to_full(uv_c)
        conf, det = keypoint_decision(vis_prob, mass, self.min_confidence, self.min_peak_mass)
        if fabric == "towel":
            perm = canonical_towel_order(uv, det, chans)
            uv, conf, det = uv[perm], conf[perm], det[perm]
        kps = tuple(Keypoint(ALL_KEYPOINTS[c][1], (float(uv[c, 0]), float(uv[c, 1])), float(conf[c]),
                             bool(det[c])) for c in chans)
        return KeypointSet(fabric, kps)
