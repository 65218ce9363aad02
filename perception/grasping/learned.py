"""``ValueMapPolicy``: the learned ``GraspPolicy`` (spatial action maps + the grasp value net).

Per call: make the primitive's R x S views of the observation, score every view pixel with that
primitive's head, mask invalid and unreachable pixels, and decode the best ones into
(C, theta, omega, phi) in the full image, best first.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.action_maps import ActionMapConfig, ViewSet, best_actions, make_views
from perception.grasping.base import PRIMITIVES, GraspAction
from perception.grasping.value_net import DEFAULT_WEIGHTS, GraspValueNet, load_value_net
from perception.keypoints.base import KeypointSet
from perception.mask import check_mask


@dataclass(frozen=True)
class ValueMapPolicyConfig:
    bf16: bool = True  # bf16 autocast on the CPU: 2-3x faster here (measured: perception/weights/README.md)
    chunk_views: int = 32  # views per forward pass (bounds memory; small chunks are not slower here)
    min_mask_px: int = 50
    min_separation_px: float = 6.0
    # torch intra-op threads (None: leave torch's setting). On a shared 2-core machine one thread
    # is several times faster than two: the second only spins while other processes hold the core.
    threads: int | None = None

    def __post_init__(self):
        if self.chunk_views < 1 or self.min_mask_px < 1 or self.min_separation_px < 0:
            raise ConfigError("chunk_views and min_mask_px must be >= 1, min_separation_px >= 0")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"threads must be >= 1 or None, got {self.threads}")


class ValueMapPolicy:
    """Implements ``perception.grasping.base.GraspPolicy``. ``reachable`` is an optional bool
    (H, W) image of pixels the arms can act on (None: the whole image)."""

    name = "learned_value_maps"

    def __init__(self, weights_path: Path | str = DEFAULT_WEIGHTS, config: ValueMapPolicyConfig | None = None,
                 reachable: np.ndarray | None = None, net: GraspValueNet | None = None,
                 action_maps: ActionMapConfig | None = None):
        self.config = config or ValueMapPolicyConfig()
        if net is not None:
            self.net, self.action_maps, self.meta = net.eval(), action_maps or ActionMapConfig(), {}
        else:
            ckpt = load_value_net(weights_path)  # MissingWeights names the training command
            self.net, self.action_maps, self.meta = ckpt.net, action_maps or ckpt.action_maps, ckpt.meta
        if reachable is not None:
            r = np.asarray(reachable)
            if r.ndim != 2 or r.dtype != bool:
                raise ConfigError(f"reachable must be a bool (H, W) image, got {r.dtype} {r.shape}")
        self.reachable = reachable
        if self.config.threads is not None:
            torch.set_num_threads(self.config.threads)

    @classmethod
    def from_weights(cls, path: Path | str, **kwargs) -> "ValueMapPolicy":
        return cls(path, **kwargs)

    @torch.no_grad()
    def value_maps(self, views: ViewSet) -> np.ndarray:
        """(N, V, V) float32 values of ``views`` under their primitive's head."""
        out = []
        x = torch.from_numpy(views.images)
        for i in range(0, len(x), self.config.chunk_views):
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.config.bf16):
                out.append(self.net(x[i:i + self.config.chunk_views], views.primitive).float())
        return torch.cat(out).numpy()

    def candidates(self, frame: RGBDFrame, mask: np.ndarray, primitive: str,
                   keypoints: KeypointSet | None = None, k: int = 5) -> list[GraspAction]:
        if primitive not in PRIMITIVES:
            raise PerceptionError(f"unknown primitive {primitive!r}; known: {PRIMITIVES}")
        if k < 1:
            raise ConfigError(f"k must be >= 1, got {k}")
        if not isinstance(frame, RGBDFrame):
            raise PerceptionError(f"expected an RGBDFrame, got {type(frame).__name__}")
        m = check_mask(mask, shape=frame.depth_m.shape, min_pixels=self.config.min_mask_px)
        if self.reachable is not None and self.reachable.shape != m.shape:
            raise PerceptionError(f"reachability image {self.reachable.shape} does not match the mask {m.shape}")
        views = make_views(frame.rgb, m, primitive, self.action_maps, self.reachable)
        if not views.valid.any():
            return []
        values = self.value_maps(views)
        found = best_actions(views, values, self.action_maps, m, self.reachable, k, self.config.min_separation_px)
        return [a for a, _ in found]


# The executive (executive/weights.py) asks for this name.
LearnedGraspPolicy = ValueMapPolicy
