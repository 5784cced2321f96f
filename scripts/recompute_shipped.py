"""Recompute the shipped records on this machine and say how far they move (relative TTS differences).

The shipped references and submissions were computed on one machine; on another CPU (other SIMD
widths, another libm) the plant's floats differ in their last bits. This script reruns every
policy of the shipped records (the best known plan replayed, the submissions' agents too) on
their days and reports, per task and policy, the largest relative TTS difference and how many days
move by more than 1e-9 and 1e-6 of their TTS. ``--perturb-ulp`` emulates another CPU on the same
machine: every diagram's tabulated speeds move up by one ulp before any network is built.

    python scripts/recompute_shipped.py --out results/recompute.json [--tasks nominal] [--perturb-ulp]

Prints the summary as JSON (docs/references_and_score.md, "Other machines", quotes it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def perturb_diagrams_by_one_ulp() -> None:
    """Move every diagram's tabulated speeds one ulp towards +inf from now on (an emulated CPU)."""
    from ramp_env.road import diagrams

    original = diagrams.Diagram.__post_init__

    def nudged(self) -> None:
        object.__setattr__(self, "speed_kmh", np.nextafter(np.asarray(self.speed_kmh, dtype=float), np.inf))
        original(self)

    diagrams.Diagram.__post_init__ = nudged


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="shipped", help="comma-separated tasks (default: every task whose references ship)")
    ap.add_argument("--skip", default="mpc", help="comma-separated policies not rerun (default mpc: minutes a task)")
    ap.add_argument("--perturb-ulp", action="store_true", help="emulate another CPU: diagrams one ulp up")
    ap.add_argument("--out", required=True, help="JSON file of the per-day differences and the summary")
    args = ap.parse_args(argv)
    if args.perturb_ulp:
        perturb_diagrams_by_one_ulp()
    from agents.protocol.references import REFERENCE, load, replay_reference, shipped_tasks, task_policy
    from agents.evaluation import run_task
    from agents.protocol.leaderboard import load_submission, submitted
    from ramp_env.road.provenance import machine
    from ramp_env.suite import get_task

    tasks = shipped_tasks() if args.tasks == "shipped" else args.tasks.split(",")
    skip = {p for p in args.skip.split(",") if p}
    subs = [load_submission(p) for p in submitted()]
    rows, days_out = [], []
    for name in tasks:
        data = load(name)[0]
        task = get_task(name)
        stored = [r for r in data["records"]] + [r for s in subs for r in s["records"] if r["task"] == name]
        for policy in dict.fromkeys(r["policy"] for r in stored):
            if policy in skip:
                continue
            mine = {r["seed"]: r["tts"] for r in stored if r["policy"] == policy}
            days = sorted(mine)
            t0 = time.perf_counter()
            if policy == REFERENCE:
                again = replay_reference(name, days)
            else:
                again = run_task(task_policy(policy, task), task, days)[0]
            rel = np.array([abs(r["tts"] - mine[r["seed"]]) / mine[r["seed"]] for r in again])
            days_out += [{"task": name, "policy": policy, "seed": r["seed"], "stored": mine[r["seed"]], "now": r["tts"]}
                         for r in again]
            rows.append({"task": name, "policy": policy, "days": len(days), "max_rel": float(rel.max()),
                         "days_above_1e-9": int((rel > 1e-9).sum()), "days_above_1e-6": int((rel > 1e-6).sum()),
                         "max_abs_vehh": float(max(abs(r["tts"] - mine[r["seed"]]) for r in again)),
                         "wall_s": round(time.perf_counter() - t0, 1)})
            print(json.dumps(rows[-1]), file=sys.stderr)
    stored_on = {json.dumps(load(n)[0]["machine"], sort_keys=True) for n in tasks}
    summary = {"machine": machine(), "stored_on": [json.loads(m) for m in stored_on], "perturb_ulp": args.perturb_ulp,
               "runs": len(days_out),
               "runs_above_1e-9": sum(abs(d["now"] - d["stored"]) > 1e-9 * d["stored"] for d in days_out),
               "runs_above_1e-6": sum(abs(d["now"] - d["stored"]) > 1e-6 * d["stored"] for d in days_out),
               "max_rel": max(r["max_rel"] for r in rows)}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"summary": summary, "rows": rows, "days": days_out}, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
