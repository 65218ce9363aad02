import numpy as np
import pytest
import torch

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError, MissingWeights, PerceptionError
from perception.grasping.action_maps import ActionMapConfig, valid_in_image
from perception.grasping.base import PRIMITIVES
from perception.grasping.learned import LearnedGraspPolicy, ValueMapPolicy
from perception.grasping.replay import GraspSample
from perception.grasping.value_net import GraspValueNet, ValueNetConfig, load_value_net, save_value_net
from perception.train_grasp import TrainConfig, evaluate_mse, executed_pixel_loss, make_batch, train


@pytest.fixture(autouse=True)
def one_torch_thread():
    """The CI machine's two cores are shared; a second intra-op thread only spins here."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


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
    with pytest.raises(MissingWeights, match="python -m perception.train_grasp"):
        load_value_net(tmp_path / "nope.pt")
    with pytest.raises(MissingWeights, match="python -m perception.train_grasp"):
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


def _synthetic_samples(n=24):
    """Reward = a function of where the executed pixel lies relative to a bright blob in the view:
    learnable from the image, so a working loss must drive the error down."""
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        view = np.zeros((4, 16, 16), np.uint8)
        bx, by = rng.integers(3, 13, 2)
        view[:, by - 2:by + 3, bx - 2:bx + 3] = 255
        x, y = rng.integers(0, 16, 2)
        reward = 0.3 if (abs(x - bx) <= 2 and abs(y - by) <= 2) else -0.1
        out.append(GraspSample(episode=i, step=0, fabric="towel", seed=i, primitive=PRIMITIVES[i % 3], rotation=0,
                               scale=0, x_px=int(x), y_px=int(y), view=view, reward=reward, coverage_before=0.5,
                               coverage_after=0.5 + reward, executed=True, skill_success=True, source="random",
                               center_px=(0.0, 0.0), angle_rad=0.0, width_px=10.0))
    return tuple(out)


def test_executed_pixel_loss_only_looks_at_the_executed_pixel():
    torch.manual_seed(0)
    net = GraspValueNet(SMALL_FCN).eval()
    samples = _synthetic_samples(6)
    b = make_batch(list(samples))
    with torch.no_grad():
        maps = {p: net(b.views, p) for p in PRIMITIVES}
        expected = torch.mean(torch.stack([(maps[s.primitive][i, s.y_px, s.x_px] - s.reward) ** 2
                                           for i, s in enumerate(samples)]))
        assert float(executed_pixel_loss(net, b)) == pytest.approx(float(expected), rel=1e-5)


def test_training_overfits_a_tiny_synthetic_set():
    samples = _synthetic_samples()
    torch.manual_seed(0)
    net0 = GraspValueNet(SMALL_FCN)
    before = evaluate_mse(net0, list(samples))
    cfg = TrainConfig(epochs=40, batch=8, lr=3e-3, val_fraction=0.0, max_minutes=1.0, bf16=False, threads=1,
                      mirror=False)
    net, report = train(samples, cfg, net=net0)
    after = evaluate_mse(net, list(samples))
    assert report.train_samples == len(samples) and report.sample_presentations == 40 * len(samples)
    assert after < 0.2 * before, (before, after)


def test_mirroring_moves_the_executed_pixel_with_the_view():
    samples = list(_synthetic_samples(4))
    b = make_batch(samples, np.array([True, False, True, False]))
    for i, s in enumerate(samples):
        y = 15 - s.y_px if i % 2 == 0 else s.y_px
        assert int(b.xy[i, 1]) == y
        assert torch.equal(b.views[i, 0, y, s.x_px], torch.tensor(s.view[0, s.y_px, s.x_px] / 255.0,
                                                                 dtype=torch.float32))


def test_failed_skills_are_penalised_in_the_target_only():
    ok, failed = _synthetic_samples(2)
    failed = GraspSample(**{**failed.__dict__, "skill_success": False, "reward": 0.0})
    b = make_batch([ok, failed], failure_penalty=0.05)
    assert b.rewards.tolist() == pytest.approx([ok.reward, -0.05])
    with pytest.raises(ConfigError):
        TrainConfig(failure_penalty=-1.0)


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
