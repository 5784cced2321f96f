"""What detector faults cost each controller: the `sensor-faults` task against `nominal` on the same
days (validation days 100-119 by default), paired per day.

    python scripts/sensor_faults_cost.py --seeds 100-119 --policies no-metering,alinea,hero,ip

Prints a Markdown table: per policy, mean TTS (veh h) on each task, the paired change (faults -
nominal, veh h and %, ± 95 % CI across days) and, with no-metering among the policies, the gain
over no metering (veh h, paired, ± 95 % CI) on each task.
"""

from __future__ import annotations

import argparse

import numpy as np

from agents.registry import resolve_policy
from agents.rollout import RunSpec, run_policy
from agents.seeds import parse_seeds
from agents.statistics import mean_ci
from ramp_env.suite import get_task


def _fmt(values: np.ndarray, digits: int = 1) -> str:
    m, ci = mean_ci(values)
    return f"{m:+.{digits}f} ± {ci:.{digits}f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="100-119", help="demand days (default: validation days 100-119)")
    p.add_argument("--policies", default="no-metering,alinea,hero,ip")
    args = p.parse_args()
    seeds = parse_seeds(args.seeds)
    if min(seeds) < 100:
        raise SystemExit("--seeds: use validation days (100 and up); test days 0-99 are for final results only")
    tasks = {name: get_task(name) for name in ("nominal", "sensor-faults")}
    tts: dict[str, dict[str, np.ndarray]] = {}
    for name in args.policies.split(","):
        tts[name] = {}
        for key, task in tasks.items():
            spec = RunSpec.of_task(task)
            records, _ = run_policy(resolve_policy(name, spec.scenario, task=spec.task), spec, seeds)
            tts[name][key] = np.array([r["tts"] for r in records])
    dark = tts.get("no-metering")
    print(f"Days {args.seeds} (n = {len(seeds)}); mean ± 95 % CI across days, paired on the same days.\n")
    print("| policy | TTS nominal (veh h) | TTS sensor-faults (veh h) | faults - nominal (veh h) | (%) "
          "| gain over no-metering, nominal (veh h) | gain, sensor-faults (veh h) |\n|---|---|---|---|---|---|---|")
    for name, t in tts.items():
        d = t["sensor-faults"] - t["nominal"]
        gains = [_fmt(dark[k] - t[k]) if dark is not None else "—" for k in tasks]
        print(f"| {name} | {t['nominal'].mean():.0f} | {t['sensor-faults'].mean():.0f} | {_fmt(d)} | "
              f"{_fmt(100.0 * d / t['nominal'], 2)} | {gains[0]} | {gains[1]} |")


if __name__ == "__main__":
    main()
