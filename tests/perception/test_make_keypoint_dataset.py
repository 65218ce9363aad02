import numpy as np

from perception.make_keypoint_dataset import _contract_names, _perturb, towel_variants, tshirt_variants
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
    kp = np.array([flat[i, :2] for i in mesh.keypoints.values()])
    rng = np.random.default_rng(0)
    folded = 0
    for _ in range(12):
        nodes = _perturb(flat, kp, rng)
        assert nodes.shape == flat.shape and np.all(np.isfinite(nodes))
        # in-plane wrinkles stay small; a fold moves nodes by many centimetres
        moved = np.linalg.norm(nodes[:, :2] - flat[:, :2], axis=1)
        folded += int(moved.max() > 0.05)
    assert 2 <= folded <= 11
