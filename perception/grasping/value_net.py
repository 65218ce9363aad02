"""The fully convolutional grasp value net: one feature extractor, one value head per primitive.

As in the paper, the feature extractor is the keypoint UNet's (``perception.keypoints.unet``):
its decoder's last full-resolution feature map feeds small per-primitive heads that output one
value per view pixel (the expected Δcoverage / flat coverage of acting there). ``backbone="fcn"``
swaps in a FlingBot-sized residual FCN instead (for comparison, or when the UNet is unavailable).
The extractor can start from the keypoint detector's trained weights (``init_from``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from pickle import UnpicklingError

import torch
import torch.nn as nn
import torch.nn.functional as F

from kinematics.errors import ConfigError, MissingWeights, PerceptionError
from perception.grasping.action_maps import ActionMapConfig
from perception.grasping.base import PRIMITIVES

TRAIN_COMMAND = "python -m learning.train_grasp"
DEFAULT_WEIGHTS = Path(__file__).resolve().parent.parent / "weights" / "grasp_value.pt"
BACKBONES = ("unet", "fcn")


@dataclass(frozen=True)
class ValueNetConfig:
    backbone: str = "unet"
    base_channels: int = 16
    unet_levels: int = 4
    fcn_blocks: int = 8
    in_channels: int = 4  # RGB + fabric mask (the keypoint UNet's older input; it now adds height)
    head_channels: int = 16
    primitives: tuple[str, ...] = PRIMITIVES

    def __post_init__(self):
        if self.backbone not in BACKBONES:
            raise ConfigError(f"unknown backbone {self.backbone!r}; known: {BACKBONES}")
        if self.base_channels < 2 or self.head_channels < 1 or self.fcn_blocks < 0:
            raise ConfigError("base_channels >= 2, head_channels >= 1, fcn_blocks >= 0 required")
        unknown = set(self.primitives) - set(PRIMITIVES)
        if unknown or not self.primitives:
            raise ConfigError(f"primitives must be a non-empty subset of {PRIMITIVES}, got {self.primitives}")


class _Residual(nn.Module):
    def __init__(self, ch: int):
        super().__init__()
        self.c1 = nn.Conv2d(ch, ch, 3, padding=1)
        self.c2 = nn.Conv2d(ch, ch, 3, padding=1)

    def forward(self, x):
        return F.relu(x + self.c2(F.relu(self.c1(x))))


class ResidualFCN(nn.Module):
    """FlingBot's value net body: conv in, residual blocks of one width, full resolution."""

    def __init__(self, in_ch: int, ch: int, blocks: int):
        super().__init__()
        self.inp = nn.Conv2d(in_ch, ch, 3, padding=1)
        self.body = nn.Sequential(*[_Residual(ch) for _ in range(blocks)])
        self.out_channels = ch

    def features(self, x):
        return self.body(F.relu(self.inp(x)))


def _unet_backbone(cfg: ValueNetConfig) -> nn.Module:
    try:
        from perception.keypoints.unet import KeypointUNet, UNetConfig
    except ImportError as e:
        raise ConfigError(f"backbone='unet' needs perception.keypoints.unet ({e}); use backbone='fcn'") from e
    net = KeypointUNet(UNetConfig(base_channels=cfg.base_channels, levels=cfg.unet_levels,
                                  in_channels=cfg.in_channels))
    net.out_channels = cfg.base_channels
    return net


class GraspValueNet(nn.Module):
    """``forward(x, primitive)``: (N, C, V, V) views -> (N, V, V) values of that primitive's head."""

    def __init__(self, config: ValueNetConfig | None = None):
        super().__init__()
        self.config = cfg = config or ValueNetConfig()
        if cfg.backbone == "unet":
            self.backbone = _unet_backbone(cfg)
        else:
            self.backbone = ResidualFCN(cfg.in_channels, cfg.base_channels, cfg.fcn_blocks)
        ch = self.backbone.out_channels
        self.heads = nn.ModuleDict({p: nn.Sequential(nn.Conv2d(ch, cfg.head_channels, 3, padding=1),
                                                     nn.ReLU(inplace=True), nn.Conv2d(cfg.head_channels, 1, 1))
                                    for p in cfg.primitives})

    def _check(self, x: torch.Tensor, primitive: str) -> None:
        if primitive not in self.heads:
            raise PerceptionError(f"this value net has no {primitive!r} head; it has {tuple(self.heads)}")
        if x.ndim != 4 or x.shape[1] != self.config.in_channels:
            raise PerceptionError(f"value net input must be (N, {self.config.in_channels}, V, V), got {tuple(x.shape)}")
        if self.config.backbone == "unet" and (x.shape[2] % 2 ** self.config.unet_levels
                                               or x.shape[3] % 2 ** self.config.unet_levels):
            raise PerceptionError(f"view size {tuple(x.shape[2:])} must be divisible by "
                                  f"{2 ** self.config.unet_levels} for a {self.config.unet_levels}-level UNet")

    def forward(self, x: torch.Tensor, primitive: str) -> torch.Tensor:
        self._check(x, primitive)
        return self.heads[primitive](self.backbone.features(x))[:, 0]

    def load_backbone_from_keypoints(self, path: Path) -> None:
        """Start the shared extractor from the keypoint detector's trained UNet (its heatmap and
        visibility heads are not part of the extractor and are ignored)."""
        if self.config.backbone != "unet":
            raise ConfigError("only the 'unet' backbone can start from keypoint weights")
        from perception.keypoints.unet import load_unet

        kp = load_unet(Path(path))
        if (kp.config.base_channels, kp.config.levels, kp.config.in_channels) != (
                self.config.base_channels, self.config.unet_levels, self.config.in_channels):
            raise ConfigError(f"keypoint UNet {kp.config} does not match this value net's backbone {self.config}")
        self.backbone.load_state_dict(kp.state_dict())


@dataclass(frozen=True)
class ValueNetCheckpoint:
    net: GraspValueNet
    action_maps: ActionMapConfig
    meta: dict = field(default_factory=dict)


def save_value_net(net: GraspValueNet, action_maps: ActionMapConfig, path: Path, meta: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"config": asdict(net.config), "action_maps": asdict(action_maps),
                "state_dict": net.state_dict(), "meta": meta or {}}, path)
    return path


def load_value_net(path: Path | str) -> ValueNetCheckpoint:
    path = Path(path)
    if not path.is_file():
        raise MissingWeights(f"grasp value net weights not found at {path}; collect data with "
                             f"`python -m learning.collect_grasps` and train them with `{TRAIN_COMMAND}`")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        cfg = dict(ckpt["config"])
        cfg["primitives"] = tuple(cfg["primitives"])
        am = dict(ckpt["action_maps"])
        am["scales"] = tuple(am["scales"])
        net = GraspValueNet(ValueNetConfig(**cfg))
        net.load_state_dict(ckpt["state_dict"])
        maps = ActionMapConfig(**am)
    except (KeyError, RuntimeError, TypeError, ValueError, EOFError, UnpicklingError) as e:
        raise PerceptionError(f"{path} is not a grasp value net checkpoint this code can load: {e}") from e
    return ValueNetCheckpoint(net.eval(), maps, dict(ckpt.get("meta", {})))
