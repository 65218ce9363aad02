"""``benchmarks.sim --resolution --log``: episodes already logged are not rerun (a 2x finer fling
episode takes minutes), the rest are run and appended, and the verdict covers both."""
import json
from types import SimpleNamespace

import benchmarks.sim as bsim


def _record(scale, seed, final):
    return json.dumps({"kind": "towel", "episode": "fling", "edge_scale": scale, "seed": seed,
                       "coverage_final": final}) + "\n"


def test_logged_episodes_are_reused_and_new_ones_appended(tmp_path, monkeypatch):
    log = tmp_path / "res.jsonl"
    log.write_text(_record(1.0, 0, 0.98) + _record(0.5, 0, 0.90))
    ran = []

    def fake_episode(cfg, label, start_seed=None, fork_path=None):
        ran.append((cfg.garment.edge_m, start_seed))
        return SimpleNamespace(coverage_final=0.97, kind="towel", label=label, nodes=1, sim_s=1.0, wall_s=1.0, rtf=1.0,
                               cpu_s=1.0, physics_steps=1, coverage_after_fling=0.99)

    monkeypatch.setattr(bsim, "scripted_episode", fake_episode)
    ok = bsim.run_resolution(("towel",), trials=2, episodes=("fling",), log_path=log)
    # seed 0 came from the log for both meshes; seed 1 ran on both
    assert [s for _, s in ran] == [1, 1]
    # default 0.98, 0.97 vs finer 0.90, 0.97: means 0.975 vs 0.935, 0.04 apart
    assert ok is False
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert len(lines) == 4 and {(r["edge_scale"], r["seed"]) for r in lines} == {(1.0, 0), (0.5, 0), (1.0, 1), (0.5, 1)}
    ran.clear()
    assert bsim.run_resolution(("towel",), trials=1, seed_start=1, episodes=("fling",), log_path=log) is True
    assert ran == []
