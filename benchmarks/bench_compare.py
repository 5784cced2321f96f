"""Throughput of another revision against this working tree, measured alternately; prints JSON.

    python benchmarks/bench_compare.py REV [--rounds 3] [--seconds 2]

A shared machine's speed drifts (here by up to 2 x within minutes), so figures from separate runs
do not compare. This checks REV out into a temporary git worktree and runs the same measurements
(this tree's ``agents/bench.py``, against each revision's ``ramp_env`` on ``PYTHONPATH``) in
alternating subprocesses, ``--rounds`` times each: simulator scenario-cycles/s at batch 1, 64, 256,
1024; single env steps/s and its ratio to CartPole-v1 (alternating bursts); native vector env
env-steps/s at N = 1, 64, 1024. Reports per revision the median over rounds, and after/before.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

MEASURE = r"""
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("ramp_bench", sys.argv[1])
bench = importlib.util.module_from_spec(spec); spec.loader.exec_module(bench)
import gymnasium as gym
s = float(sys.argv[2])
out = {f"sim_batch_{n}": bench.simulator_cycles_per_s(n, s) for n in (1, 64, 256, 1024)}
ours, cart, ratio = bench.single_vs_reference(bench.ID, "CartPole-v1", 2 * s)
out.update(single_steps_per_s=ours, single_ratio_to_cartpole=ratio)
native = lambda n: gym.make_vec(bench.ID, num_envs=n, vectorization_mode="vector_entry_point")
out.update({f"vector_N{n}": bench.vector_steps_per_s(native, n, s) for n in (1, 64, 1024)})
print(json.dumps(out))
"""


def measure(tree: Path, seconds: float) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    res = subprocess.run([sys.executable, "-c", MEASURE, str(HERE / "agents" / "bench.py"), str(seconds)], cwd=tree,
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the other revision (e.g. a commit before a change)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=2.0, help="measuring time per case (s)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "-C", str(HERE), "worktree", "add", "-q", "--detach", str(other), args.rev], check=True)
        try:
            runs: dict[str, list[dict]] = {args.rev: [], "working tree": []}
            for _ in range(args.rounds):
                runs[args.rev].append(measure(other, args.seconds))
                runs["working tree"].append(measure(HERE, args.seconds))
        finally:
            subprocess.run(["git", "-C", str(HERE), "worktree", "remove", "--force", str(other)], check=True)
    medians = {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for name, rs in runs.items()}
    before, after = medians[args.rev], medians["working tree"]
    report = {name: {k: round(v, 3) for k, v in m.items()} for name, m in medians.items()}
    report["after_over_before"] = {k: round(after[k] / before[k], 2) for k in before}
    print(json.dumps(report, indent=2))
