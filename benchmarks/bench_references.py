"""Cost of score version 2's grid references, serial and as Ray tasks on 1 and 2 local workers; prints JSON.

    python benchmarks/bench_references.py [--task nominal] [--days 0-3] [--workers 1,2]

Runs :func:`agents.protocol.stochastic_plan.compute_day` (the stochastic plan's search over its sampled draws,
then every classical controller and the plan on the protocol's draws of the day) for each day:
serially in this process, then through :mod:`agents.protocol.fanout` on a local Ray of each ``--workers``
count. Reports wall seconds, CPU seconds per day and per (day, draw) case, the speed-up over the
serial run, whether every worker count gave the serial run's plans bit for bit, and, labelled as an
extrapolation, the wall time of a task's whole grid (the protocol's days) on 16 workers and on 64
(a small cluster) from the measured per-day cost and the measured efficiency at the largest count
(days are independent jobs; the extrapolation assumes that efficiency holds, which more cores than
memory bandwidth allows would not).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from agents.protocol import fanout, grid_score
from agents.protocol.stochastic_plan import compute_day
from agents.seeds import parse_seeds
from ramp_env.suite import get_task


def timed_day(task_name: str, day: int, draws: list[int]) -> tuple[dict, dict, float]:
    """``compute_day`` and the CPU seconds its process spent on it (all its threads)."""
    t0 = time.process_time()
    data, plan = compute_day(get_task(task_name), day, draws)
    return data, plan, time.process_time() - t0


def run(task: str, days: list[int], draws: list[int], address: str | None, workers: int | None) -> dict:
    t0 = time.perf_counter()
    out = fanout.run(timed_day, [(task, d, draws) for d in days], lambda a, r: None, address=address, num_cpus=workers)
    wall = time.perf_counter() - t0
    cpu = sum(r[2] for r in out)
    return {"wall_s": round(wall, 2), "cpu_s_per_day": round(cpu / len(days), 2),
            "cpu_s_per_case": round(cpu / (len(days) * len(draws)), 3),
            "plans": [r[1] for r in out]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="nominal")
    ap.add_argument("--days", default="0-3", help="days measured (default 0-3)")
    ap.add_argument("--workers", default="1,2", help="local Ray worker counts (default 1,2)")
    args = ap.parse_args()
    proto = grid_score.protocol()
    days, draws = parse_seeds(args.days), list(range(int(proto["test_draws"])))
    grid_days = len(parse_seeds(proto["test_days"]))
    serial = run(args.task, days, draws, None, None)
    report = {"task": args.task, "days": len(days), "draws": len(draws), "serial": {k: v for k, v in serial.items() if k != "plans"}}
    best = None
    for n in [int(w) for w in args.workers.split(",")]:
        r = run(args.task, days, draws, fanout.LOCAL, n)
        same = all(np.array_equal(a[k], b[k]) for a, b in zip(r.pop("plans"), serial["plans"]) for k in a)
        # jobs run in whole waves of n: the ideal wall is ceil(days / n) days' serial time
        ideal = math.ceil(len(days) / n) * serial["wall_s"] / len(days)
        r.update({"speedup_vs_serial": round(serial["wall_s"] / r["wall_s"], 2), "efficiency": round(ideal / r["wall_s"], 2),
                  "same_plans_as_serial": bool(same)})
        report[f"ray_{n}_workers"] = r
        best = (n, r["efficiency"])
    per_day = serial["wall_s"] / len(days)
    report["extrapolated_full_grid_wall_s"] = {
        "note": f"extrapolated, not measured: {grid_days} days at the serial wall per day, on n workers at the measured "
                f"efficiency of {best[0]} workers ({best[1]})",
        "serial": round(grid_days * per_day), **{f"{n}_workers": round(math.ceil(grid_days / n) * per_day / best[1])
                                                  for n in (16, 64)}}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
