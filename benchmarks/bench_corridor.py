"""The ``corridor`` task's cost against the paper's motorway (``nominal``) in the same run; prints JSON.

    python benchmarks/bench_corridor.py [--seconds 3] [--oracle-days 2]

* single env through ``gym.make`` (steps/s), the two ids in alternating bursts (medians), and the ratio;
* native vector env at N = 1, 64, 1024 (env-steps/s) of each;
* the oracle's wall seconds per day at its default budget (:class:`baselines.oracle.OracleParams`),
  warm starts included, on validation days 100, 101, ... (never test days), and its planning share.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym

from agents.actors import OracleActor
from agents.bench import single_vs_reference, vector_steps_per_s
from ramp_env.suite import get_task
from ramp_env.envs.vector_env import RampMeteringVectorEnv

VALIDATION_START = 100


def oracle_seconds_per_day(task: str, days: int) -> dict:
    """Oracle wall time per day (s) on ``days`` validation days in one batch, warm starts included."""
    seeds = list(range(VALIDATION_START, VALIDATION_START + days))
    venv = RampMeteringVectorEnv(days, get_task(task).env_options())
    venv.reset(seed=seeds)
    t0 = time.perf_counter()
    actor = OracleActor(venv, seeds)
    wall = time.perf_counter() - t0
    return {"days": days, "seconds_per_day": round(wall / days, 2),
            "planning_seconds_per_day": round(actor.result.wall_s / days, 2), "evaluations_per_day": actor.result.evaluations}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per case (s)")
    ap.add_argument("--oracle-days", type=int, default=2, help="validation days the oracle plans per task (0: skip)")
    args = ap.parse_args()
    corridor, nominal = get_task("corridor").env_id, get_task("nominal").env_id
    ours, ref, ratio = single_vs_reference(corridor, nominal, 2 * args.seconds)
    out: dict = {"single_steps_per_s": {"corridor": round(ours), "nominal": round(ref), "ratio": round(ratio, 3)}}
    for n in (1, 64, 1024):
        out[f"native_N{n}_env_steps_per_s"] = {
            name: round(vector_steps_per_s(lambda k, i=env_id: gym.make_vec(i, num_envs=k, vectorization_mode="vector_entry_point"),
                                           n, args.seconds))
            for name, env_id in (("corridor", corridor), ("nominal", nominal))}
    if args.oracle_days > 0:
        out["oracle"] = {name: oracle_seconds_per_day(name, args.oracle_days) for name in ("corridor", "nominal")}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
