"""Run one state generation in a fresh Python interpreter and hand the result back.

pybullet's self-colliding cloth (the T-shirt) gives results that depend on what the process
simulated before, even through a new client and ``resetSimulation``; a new interpreter is the one
reset found to make a seed reproduce bit for bit. A plain ``subprocess`` is used rather than
``multiprocessing`` spawn, which re-imports the caller's ``__main__`` and so breaks scripts that
lack an ``if __name__ == "__main__"`` guard. The job and the result travel as pickle files
(pybullet prints to stdout, so stdout cannot carry them).

    python -m sim.state_process JOB.pkl RESULT.pkl
"""
from __future__ import annotations

import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from sim.errors import ClothUnstable, SimError


def generate_in_new_world(world_config, arms_config, state_config, name: str, seed: int):
    """Build a world from picklable configs and generate one state in it."""
    from kinematics.dual_arm import DualArm
    from sim.states import StateGenerator
    from sim.world import PybulletWorld

    with PybulletWorld(world_config, DualArm(arms_config)) as scratch:
        return StateGenerator(state_config).generate(scratch, name, seed)


def generate_in_new_process(job: tuple, timeout_s: float = 1800.0) -> tuple[np.ndarray, float]:
    """``generate_in_new_world(*job)`` in a child interpreter; its cloth failures re-raise here."""
    with tempfile.TemporaryDirectory(prefix="fabricfold_state_") as d:
        job_path, out_path = Path(d) / "job.pkl", Path(d) / "result.pkl"
        job_path.write_bytes(pickle.dumps(job))
        proc = subprocess.run([sys.executable, "-m", "sim.state_process", str(job_path), str(out_path)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=timeout_s)
        if not out_path.exists():
            tail = proc.stderr.strip().splitlines()[-5:]
            raise SimError(f"state generation process exited with code {proc.returncode} and no result: "
                           + " | ".join(tail))
        status, payload = pickle.loads(out_path.read_bytes())
    if status == "ok":
        nodes, coverage = payload
        return np.asarray(nodes), float(coverage)
    kind, message = payload
    raise (ClothUnstable if kind == "ClothUnstable" else SimError)(message)


def _main(argv: list[str]) -> int:
    job_path, out_path = Path(argv[0]), Path(argv[1])
    job = pickle.loads(job_path.read_bytes())
    try:
        result = ("ok", generate_in_new_world(*job))
    except SimError as e:
        # Re-raised in the parent by name: exception classes with custom __init__ do not unpickle.
        result = ("error", (type(e).__name__, str(e)))
    out_path.write_bytes(pickle.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
