import dataclasses
import hashlib
import json
import os
import subprocess
from dataclasses import replace

import pytest

from executive import provenance
from executive.jsonable import to_plain
from executive.provenance import (PACKAGES, common_config, describe, git_state, portable_argv, portable_path,
                                  sha256_file, weights_record)
from trees.config import TreeConfig
from trees.gate import PAPER_GATE


def assert_every_field(obj, plain, where="config", values=True):
    """Fails when ``plain`` (a ``to_plain`` dict read back from JSON) lacks a field of the dataclass
    ``obj``, at any depth (dataclasses inside dicts and tuples too); with ``values`` the leaves must
    also equal ``obj``'s."""
    if dataclasses.is_dataclass(obj):
        assert isinstance(plain, dict), f"{where}: {plain!r} is not a dict"
        names = [f.name for f in dataclasses.fields(obj)]
        assert sorted(plain) == sorted(names), f"{where}: fields {sorted(plain)} != {sorted(names)}"
        for n in names:
            assert_every_field(getattr(obj, n), plain[n], f"{where}.{n}", values)
    elif isinstance(obj, dict):
        assert isinstance(plain, dict) and sorted(plain) == sorted(map(str, obj)), where
        for k, v in obj.items():
            assert_every_field(v, plain[str(k)], f"{where}[{k!r}]", values)
    elif isinstance(obj, (list, tuple)):
        assert isinstance(plain, list) and len(plain) == len(obj), where
        for i, (a, b) in enumerate(zip(obj, plain)):
            assert_every_field(a, b, f"{where}[{i}]", values)
    elif values:  # without values, leaves are not compared (None: differed between trials)
        assert plain == obj, f"{where}: {plain!r} != {obj!r}"


def _paper_config():
    base = TreeConfig(seed=2004)
    unfold = replace(base.unfold, flat_gate=PAPER_GATE,
                     stall_escape=replace(base.unfold.stall_escape, enabled=False),
                     policy=replace(base.unfold.policy, drag_below_ratio=1.0, mode="pp+pd"))
    return replace(base, unfold=unfold)


@pytest.mark.parametrize("config", [TreeConfig(), _paper_config()], ids=["default", "paper-gate"])
def test_every_tree_config_field_survives_json(config):
    back = json.loads(json.dumps(to_plain(config), allow_nan=False))
    assert_every_field(config, back)


def test_the_field_check_fails_on_a_dropped_field():
    plain = to_plain(TreeConfig())
    del plain["unfold"]["stall_escape"]["below_s2_only"]
    with pytest.raises(AssertionError, match="stall_escape"):
        assert_every_field(TreeConfig(), plain)


def test_to_plain_refuses_what_it_cannot_write():
    with pytest.raises(TypeError):
        to_plain(object())


def _git(repo, *args):
    subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
                   check=True, capture_output=True)


@pytest.fixture
def repo(tmp_path, monkeypatch):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    r = tmp_path / "repo"
    r.mkdir()
    _git(r, "init", "-q")
    (r / "code.py").write_text("x = 1\n")
    _git(r, "add", "code.py")
    _git(r, "commit", "-q", "-m", "first")
    return r


def test_git_state_clean_then_dirty(repo):
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    assert git_state(repo) == {"commit": head, "dirty": False}
    (repo / "notes.txt").write_text("untracked files do not make a tree dirty\n")
    assert git_state(repo)["dirty"] is False
    (repo / "code.py").write_text("x = 2\n")
    assert git_state(repo) == {"commit": head, "dirty": True}


def test_git_state_outside_a_checkout_or_without_git(tmp_path, monkeypatch, repo):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    plain = tmp_path / "plain"
    plain.mkdir()
    assert git_state(plain) == {"commit": None, "dirty": None}

    def no_git(*a, **k):
        raise FileNotFoundError("git")

    monkeypatch.setattr(provenance.subprocess, "run", no_git)
    assert git_state(repo) == {"commit": None, "dirty": None}


def test_sha256_of_a_known_file_and_its_cache(tmp_path):
    f = tmp_path / "w.pt"
    f.write_bytes(b"abc")
    abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    cache = {}
    assert sha256_file(f, cache) == abc
    st = f.stat()
    f.write_bytes(b"abd")  # same size; with the old mtime back the cached digest is returned
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert sha256_file(f, cache) == abc
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert sha256_file(f, cache) == hashlib.sha256(b"abd").hexdigest()
    assert sha256_file(f) == hashlib.sha256(b"abd").hexdigest()


def test_paths_in_records_are_relative_or_bare_names(tmp_path, repo):
    w = repo / "weights" / "unet.pt"
    w.parent.mkdir()
    w.write_bytes(b"abc")
    outside = tmp_path / "elsewhere.pt"
    outside.write_bytes(b"abc")
    assert portable_path(w, repo) == "weights/unet.pt"
    assert portable_path(outside, repo) == "elsewhere.pt"
    assert portable_argv(["--keypoint-weights", str(w), f"--out={repo / 'runs'}", "--seed", "3", str(outside),
                          "--out", "rel/x"], repo) == [
        "--keypoint-weights", "weights/unet.pt", "--out=runs", "--seed", "3", "elsewhere.pt", "--out", "rel/x"]
    rec = weights_record({"keypoint_unet": w, "grasp_value": None, "missing": repo / "nope.pt"}, repo)
    assert set(rec) == {"keypoint_unet", "missing"}
    assert rec["keypoint_unet"] == {"path": "weights/unet.pt", "sha256": hashlib.sha256(b"abc").hexdigest(),
                                    "bytes": 3}
    assert rec["missing"]["sha256"] is None and "error" in rec["missing"]


def test_describe_names_code_seeds_split_weights_and_packages(repo):
    block = describe(TreeConfig(seed=9003), ["--seed", "9003"], "executive.run", [9003], {}, repo)
    assert block["commit"] and block["dirty"] is False
    assert block["seeds"] == [9003] and block["seed_split"] == "evaluation"
    assert block["command"] == "python -m executive.run --seed 9003"
    assert set(block["packages"]) == set(PACKAGES) and block["packages"]["numpy"]
    assert_every_field(TreeConfig(seed=9003), json.loads(json.dumps(block))["config"])
    assert describe(TreeConfig(), [], "x", [2000, 9000], {}, repo)["seed_split"] == "mixed"


def test_common_config_blanks_what_differs_and_keeps_every_field():
    # Two trials of an evaluation: other seed, other policy mode, the rest shared.
    a = TreeConfig(seed=2000)
    b = replace(a, seed=2001, unfold=replace(a.unfold, policy=replace(a.unfold.policy, mode="fling")))
    merged = common_config([a, b])
    assert merged["seed"] is None and merged["unfold"]["policy"]["mode"] is None
    assert merged["unfold"]["max_actions"] == 20 and merged["unfold"]["policy"]["s1"] == 0.65
    assert_every_field(a, merged, values=False)
    assert common_config([a, a]) == to_plain(a)
    # A mapping that differs is blanked as a whole (the paper's gate has no towel bar).
    assert common_config([a, _paper_config()])["unfold"]["flat_gate"]["min_coverage"] is None


def test_run_summary_carries_the_provenance(tmp_path):
    from fake_services import FakeWorld, fake_services

    from executive.run import main, parse_options

    weights = tmp_path / "unet.pt"
    weights.write_bytes(b"fake weights")
    world = FakeWorld(coverage=0.9, uv={})  # gate closed: the loop acts until the budget
    argv = ["--tree", "unfold", "--seed", "2003", "--max-actions", "2", "--paper-gate",
            "--keypoint-weights", str(weights), "--out", str(tmp_path / "run")]
    assert main(argv, services=fake_services(world)) == 1
    text = (tmp_path / "run" / "summary.json").read_text()
    block = json.loads(text)["provenance"]
    assert set(block) >= {"commit", "dirty", "command", "argv", "seeds", "seed_split", "weights", "config",
                          "packages"}
    assert block["seeds"] == [2003] and block["seed_split"] == "development"
    assert block["argv"][:4] == ["--tree", "unfold", "--seed", "2003"]
    assert block["weights"] == {"keypoint_unet": {"path": "unet.pt", "bytes": 12,
                                                  "sha256": hashlib.sha256(b"fake weights").hexdigest()}}
    config = parse_options(argv).config
    assert config.unfold.flat_gate == PAPER_GATE
    assert_every_field(config, block["config"])
    assert str(tmp_path) not in json.dumps(block)  # no machine paths
    assert block["argv"][-4:] == ["--keypoint-weights", "unet.pt", "--out", "run"]


def test_a_record_names_the_code_the_process_imported_not_head_when_it_is_written(monkeypatch):
    import executive.provenance as prov
    from trees.config import TreeConfig

    monkeypatch.setattr(prov, "git_state", lambda repo=prov.REPO_ROOT: {"commit": "later", "dirty": False})
    block = prov.describe(TreeConfig(), [], "executive.run", [2000], {})
    assert block["commit"] == prov.CODE_AT_IMPORT["commit"] != "later"
