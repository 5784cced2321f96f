"""The Hegyi benchmark with both actuators (issue 25): ``hegyi2005`` on METANET, no control,
metering only and metering + VSL (mpc; the classical alinea / alinea+mtfc beside them), one
deterministic day; prints one JSON line per run and writes them, with the machine, to ``--out``.

    python scripts/hegyi_vsl_benchmark.py [--out results/hegyi_vsl.json] [names...]
    python scripts/hegyi_vsl_benchmark.py --out docs/hegyi_vsl.json      # the numbers docs/vsl.md shows
    python scripts/hegyi_vsl_benchmark.py --out results/hegyi_search.json "mpc-80s metering+vsl" ...  # issue 34's study

The rows with speed limits depend on the CPU: the CMA-ES of mpc and oracle draws from the
eigenvectors LAPACK returns, and OpenBLAS picks its kernel by CPU, so on another machine the search
takes another path (docs/vsl.md states the measured spread)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from agents.actors import MpcActor, OracleActor
from agents.registry import resolve_policy
from agents.rollout import Policy, RunSpec, run_policy
from baselines.mpc import MpcParams
from baselines.oracle import OracleParams

RUNS = {  # name: (policy, vsl)
    "no-control": ("no-metering", False),
    "alinea": ("alinea", False),
    "alinea+mtfc": ("alinea+mtfc", True),
    "mpc metering": ("mpc", False),
    "mpc metering+vsl": ("mpc", True),
    "mpc-dark metering": ("mpc-dark", False),
    "mpc-dark metering+vsl": ("mpc-dark", True),
    "oracle metering": ("oracle", False),
    "oracle metering+vsl": ("oracle", True),
    "oracle-360s metering": ("oracle-360s", False),
    "oracle-360s metering+vsl": ("oracle-360s", True),
}
#: The search study of issue 34 (docs/vsl.md), run only when named: not in docs/hegyi_vsl.json.
STUDY_RUNS = {
    "mpc-80s metering": ("mpc-80s", False),
    "mpc-80s metering+vsl": ("mpc-80s", True),
    "oracle-wide metering": ("oracle-wide", False),
    "oracle-wide metering+vsl": ("oracle-wide", True),
    "oracle-wide-200s metering": ("oracle-wide-200s", False),
}


#: The non-default planners of the rows: name -> MpcParams or OracleParams.
PLANNER_PARAMS = {
    "mpc-dark": MpcParams(allow_dark=True),  # the planner may also switch the signal dark (rate 1), as Hegyi's r in [0, 1]
    "mpc-80s": MpcParams(replan_cycles=2),  # replans every 80 s (2 cycles), not 320 s; sym-metanet's replans every 60 s
    "oracle-360s": OracleParams(block_s=360.0),  # blocks of 360 s (9 cycles; the mpc plans 320 s blocks): 25 over the day
    "oracle-wide": OracleParams(popsize=512, generations=40),  # 16 x the population, half the generations: 8 x the samples
    "oracle-wide-200s": OracleParams(block_s=200.0, popsize=512, generations=40),  # and 45 blocks of 200 s
}


def policy(name: str) -> Policy:
    """The policy of a row: a planner of :data:`PLANNER_PARAMS`, else the registry's."""
    params = PLANNER_PARAMS.get(name)
    if isinstance(params, MpcParams):
        return Policy(name, {}, lambda venv, seeds: MpcActor(venv, seeds, params), privileged=True)
    if isinstance(params, OracleParams):
        return Policy(name, {}, lambda venv, seeds: OracleActor(venv, seeds, params), privileged=True, causal=False)
    return resolve_policy(name, "hegyi2005")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help=f"rows to run (default all of {list(RUNS)}; also, by name: {list(STUDY_RUNS)})")
    ap.add_argument("--out", default="results/hegyi_vsl.json", help="JSON of the rows and the machine")
    args = ap.parse_args(argv)
    valid = {**RUNS, **STUDY_RUNS}
    unknown = [r for r in args.runs if r not in valid]
    if unknown:
        ap.error(f"unknown run(s) {unknown}; valid: {list(valid)}")
    from agents import files
    from ramp_env.road.provenance import machine

    rows = []
    for label in args.runs or RUNS:
        name, vsl = valid[label]
        t0, cpu0 = time.perf_counter(), time.process_time()
        rec = run_policy(policy(name), RunSpec.of_scenario("hegyi2005", plant="metanet", vsl=vsl), [0])[0][0]
        rows.append({"run": label, "tts_vehh": round(rec["tts"], 2), "max_queue_veh": round(rec["max_queue"], 1),
                     "wall_s": round(time.perf_counter() - t0, 1), "cpu_s": round(time.process_time() - cpu0, 1)})
        print(json.dumps(rows[-1]), flush=True)
        files.write_json(Path(args.out), {"machine": machine(), "runs": rows})  # after every row: a long run keeps what it has
    return 0


if __name__ == "__main__":
    sys.exit(main())
