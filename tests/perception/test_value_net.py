import numpy as np
import pytest
import torch

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError, MissingWeights, PerceptionError
from perception.grasping.action_maps import ActionMapConfig, valid_in_image
from perception.grasping.base import PRIMITIVES
from perception.grasping.learned import LearnedGraspPolicy, ValueMapPolicy
from perception.grasping.value_net import GraspValueNet, ValueNetConfig, load_value_net, save_value_net


pytestmark = pytest.mark.usefixtures("one_torch_thread")


SMALL_FCN = ValueNetConfig(backbone="fcn", base_channels=8, fcn_blocks=2, head_channels=8)


@pytest.mark.parametrize("cfg", [ValueNetConfig(), SMALL_FCN], ids=["unet", "fcn"])
def test_every_head_scores_every_view_pixel(cfg):
    net = GraspValueNet(cfg).eval()
    x = torch.rand(2, 4, 32, 32)
    with torch.no_grad():
        for p in PRIMITIVES:
            assert net(x, p).shape == (2, 32, 32)
        # fully convolutional: another view size works too
        assert net(torch.rand(1, 4, 16, 48), "fling").shape == (1, 16, 48)


def test_value_net_refuses_bad_input():
    net = GraspValueNet(ValueNetConfig())
    with pytest.raises(PerceptionError, match="no 'throw' head"):
        net(torch.rand(1, 4, 64, 64), "throw")
    with pytest.raises(PerceptionError, match="input must be"):
        net(torch.rand(1, 3, 64, 64), "fling")
    with pytest.raises(PerceptionError, match="divisible"):
        net(torch.rand(1, 4, 60, 64), "fling")
    with pytest.raises(ConfigError):
        ValueNetConfig(backbone="resnet")


def test_missing_weights_name_the_training_command(tmp_path):
    with pytest.raises(MissingWeights, match="train_grasp"):
        load_value_net(tmp_path / "nope.pt")
    with pytest.raises(MissingWeights, match="train_grasp"):
        ValueMapPolicy(tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(PerceptionError, match="not a grasp value net checkpoint"):
        load_value_net(bad)


def _frame_and_mask():
    rgb = np.zeros((480, 640, 3), np.uint8)
    mask = np.zeros((480, 640), bool)
    mask[150:330, 200:450] = True
    rgb[mask] = (180, 40, 40)
    cam = PinholeCamera(640, 480, 615.0, 615.0, 320.0, 239.0, np.eye(4))
    return RGBDFrame(rgb=rgb, depth_m=np.ones((480, 640)), camera=cam), mask


def test_saved_weights_load_into_a_policy_that_returns_valid_actions(tmp_path):
    torch.manual_seed(0)
    net = GraspValueNet(SMALL_FCN)
    maps = ActionMapConfig(scales=(0.5, 0.8, 1.2), fling_rotations=4, directed_rotations=6)
    path = save_value_net(net, maps, tmp_path / "gv.pt", {"samples": 0})
    policy = LearnedGraspPolicy.from_weights(path)
    assert policy.meta == {"samples": 0} and policy.action_maps == maps
    frame, mask = _frame_and_mask()
    for p in PRIMITIVES:
        acts = policy.candidates(frame, mask, p, k=4)
        assert 1 <= len(acts) <= 4 and all(a.primitive == p for a in acts)
        assert [a.value for a in acts] == sorted((a.value for a in acts), reverse=True)
        assert all(valid_in_image(a, mask, None) for a in acts)
    x = torch.rand(2, 4, 64, 64)
    with torch.no_grad():
        assert torch.allclose(net.eval()(x, "fling"), policy.net(x, "fling"))
    with pytest.raises(PerceptionError, match="shape"):
        policy.candidates(frame, mask[:100], "fling")


def test_shared_extractor_starts_from_keypoint_unet_weights(tmp_path):
    from perception.keypoints.unet import KeypointUNet, UNetConfig, save_unet

    torch.manual_seed(1)
    kp = KeypointUNet(UNetConfig(base_channels=8, levels=2, in_channels=4))  # the value net's RGB + mask input
    path = save_unet(kp, tmp_path / "kp.pt")
    net = GraspValueNet(ValueNetConfig(base_channels=8, unet_levels=2))
    net.load_backbone_from_keypoints(path)
    x = torch.rand(1, 4, 16, 16)
    with torch.no_grad():
        net.eval()
        kp.eval()
        assert torch.allclose(net.backbone.features(x), kp.features(x))
    with pytest.raises(ConfigError, match="does not match"):
        GraspValueNet(ValueNetConfig(base_channels=16, unet_levels=2)).load_backbone_from_keypoints(path)
    with_height = save_unet(KeypointUNet(UNetConfig(base_channels=8, levels=2)), tmp_path / "kp5.pt")
    with pytest.raises(ConfigError, match="in_channels=5"):
        GraspValueNet(ValueNetConfig(base_channels=8, unet_levels=2)).load_backbone_from_keypoints(with_height)
    with pytest.raises(ConfigError, match="only the 'unet'"):
        GraspValueNet(SMALL_FCN).load_backbone_from_keypoints(path)
