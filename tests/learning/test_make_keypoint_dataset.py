import numpy as np

from learning.make_keypoint_dataset import _contract_names, _perturb, towel_variants, tshirt_variants
from sim.garments import TowelSpec, TShirtSpec, make_mesh



def test_variants_match_the_papers_dataset_shape():
    towels = towel_variants(10)
    assert len({(v["width_m"], v["height_m"]) for v in towels}) == 10
    shirts = tshirt_variants()
    assert len(shirts) >= 4
    for v in towels:
        TowelSpec(**{k: x for k, x in v.items() if k != "kind"})  # valid specs (raise otherwise)
    for v in shirts:
        TShirtSpec(**{k: x for k, x in v.items() if k != "kind"})


def test_tshirt_names_follow_the_perception_contract():
    mesh = make_mesh(TShirtSpec())
    names = _contract_names(mesh)
    for sim_name, i in mesh.keypoints.items():
        side = "left" if mesh.vertices_m[i, 0] > 0 else "right"  # +x = image right = wearer's left
        assert names[sim_name] == side + "_" + sim_name.split("_", 1)[1]
    assert sorted(names.values()) == sorted(["left_shoulder", "right_shoulder", "left_sleeve", "right_sleeve",
                                             "left_waist", "right_waist"])


def test_perturbation_keeps_the_mesh_and_sometimes_folds():
    mesh = make_mesh(TowelSpec())
    flat = mesh.vertices_m + [0, 0, 0.002]
    kp = np.array(list(mesh.keypoints.values()))
    rng = np.random.default_rng(0)
    folded = 0
    for _ in range(12):
        nodes = _perturb(flat, kp, rng)
        assert nodes.shape == flat.shape and np.all(np.isfinite(nodes))
        # in-plane wrinkles stay small; a fold moves nodes by many centimetres
        moved = np.linalg.norm(nodes[:, :2] - flat[:, :2], axis=1)
        folded += int(moved.max() > 0.05)
    assert 2 <= folded <= 11


def _folded_fraction(nodes, flat):
    """The fraction of nodes a fold carried (moved > 5 cm in the plane; wrinkles move them less)."""
    moved = np.linalg.norm(nodes[:, :2] - flat[:, :2], axis=1) > 0.05
    return moved.mean()


def test_layered_states_fold_more_of_the_shirt_than_single_folds():
    mesh = make_mesh(TShirtSpec())
    flat = mesh.vertices_m + [0, 0, 0.002]
    kp = np.array(list(mesh.keypoints.values()))
    single = [_folded_fraction(_perturb(flat, kp, np.random.default_rng(s)), flat) for s in range(20)]
    layered = [_folded_fraction(_perturb(flat, kp, np.random.default_rng(s), layered=True), flat) for s in range(20)]
    # a single-fold state is flat 40 % of the time; a layered one always has a fold, mostly two or more
    assert sum(f > 0 for f in layered) >= 18
    assert np.mean(layered) > 1.5 * np.mean(single)
    for s in range(5):
        nodes = _perturb(flat, kp, np.random.default_rng(s), layered=True)
        assert nodes.shape == flat.shape and np.all(np.isfinite(nodes))


def _fake_render_states(variant, n_states, angles_deg, rng, settle_s=0.7, stats=None, layered=False):
    """Stands in for the simulator: tiny frames, keypoints spread over the view."""
    from kinematics.camera import PinholeCamera, RGBDFrame
    from learning.make_keypoint_dataset import RenderedState
    from perception.keypoints.base import KEYPOINT_NAMES

    m = np.eye(4)  # 1 m above the table, looking down
    m[:3, :3] = np.diag([1.0, -1.0, -1.0])
    m[2, 3] = 1.0
    cam = PinholeCamera(64, 48, 50.0, 50.0, 32.0, 24.0, m)
    for _ in range(n_states * len(angles_deg)):
        rng.random()  # the real renderer draws too; the split must not depend on how much
        names = KEYPOINT_NAMES[variant["kind"]]
        pts = {n: np.array([0.1 * (i % 3) - 0.1, 0.08 * (i // 3) - 0.08, 0.0]) for i, n in enumerate(names)}
        frame = RGBDFrame(np.zeros((cam.height_px, cam.width_px, 3), np.uint8),
                          np.full((cam.height_px, cam.width_px), 1.0, np.float32), cam)
        yield RenderedState(frame, pts, 0.9)


def _groups(path):
    from perception.keypoints.dataset import read_coco
    return {s.group for s in read_coco(path)}


def test_layered_states_leave_the_single_fold_split_unchanged(tmp_path, monkeypatch):
    import learning.make_keypoint_dataset as mkd

    monkeypatch.setattr(mkd, "render_states", _fake_render_states)
    base = ["--towel-variants", "3", "--towel-states", "2", "--tshirt-states", "2", "--towel-step-deg", "90",
            "--tshirt-step-deg", "180"]
    assert mkd.main(base + ["--out", str(tmp_path / "a"), "--layered-tshirt-states", "0",
                            "--layered-towel-states", "0"]) == 0
    assert mkd.main(base + ["--out", str(tmp_path / "b"), "--layered-tshirt-states", "2"]) == 0
    for split in ("train.json", "val.json"):
        a, b = _groups(tmp_path / "a" / split), _groups(tmp_path / "b" / split)
        assert a == {g for g in b if "_s" in g}
    layered = _groups(tmp_path / "b" / "train.json") | _groups(tmp_path / "b" / "val.json")
    layered = {g for g in layered if "_l" in g}
    # 3 towel sizes x 1 + 4 shirt shapes x 2, each group named after its own variant
    assert len(layered) == 3 + 4 * 2
    assert {g.split("_")[0] for g in layered} == {f"v{i}" for i in range(3)} | {f"v{i}" for i in range(3, 7)}
    assert _groups(tmp_path / "b" / "val.json") & layered  # the layered family is held out too


def test_negative_state_counts_are_refused(tmp_path):
    import pytest

    from learning.make_keypoint_dataset import main

    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), "--layered-tshirt-states", "-1"])
