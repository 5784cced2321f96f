"""The Hegyi benchmark with both actuators (issue 25): ``hegyi2005`` on METANET, no control,
metering only and metering + VSL (mpc; the classical alinea / alinea+mtfc beside them), one
deterministic day; prints one JSON line per run and writes them, with the machine, to ``--out``.

    python scripts/hegyi_vsl_benchmark.py [--out results/hegyi_vsl.json] [names...]
    python scripts/hegyi_vsl_benchmark.py --out docs/hegyi_vsl.json      # the numbers docs/vsl.md shows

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


def policy(name: str) -> Policy:
    if name == "mpc-dark":  # the planner may also switch the signal dark (rate 1), as Hegyi's r in [0, 1]
        return Policy(name, {}, lambda venv, seeds: MpcActor(venv, seeds, MpcParams(allow_dark=True)), privileged=True)
    if name == "oracle-360s":  # blocks of 360 s (9 cycles; the mpc plans 320 s blocks): 25 over the day, not 15
        return Policy(name, {}, lambda venv, seeds: OracleActor(venv, seeds, OracleParams(block_s=360.0)),
                      privileged=True, causal=False)
    return resolve_policy(name, "hegyi2005")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help=f"rows to run (default all): {list(RUNS)}")
    ap.add_argument("--out", default="results/hegyi_vsl.json", help="JSON of the rows and the machine")
    args = ap.parse_args(argv)
    unknown = [r for r in args.runs if r not in RUNS]
    if unknown:
        ap.error(f"unknown run(s) {unknown}; valid: {list(RUNS)}")
    from agents import files
    from ramp_env.road.provenance import machine

    rows = []
    for label in args.runs or RUNS:
        name, vsl = RUNS[label]
        t0 = time.perf_counter()
        rec = run_policy(policy(name), RunSpec.of_scenario("hegyi2005", plant="metanet", vsl=vsl), [0])[0][0]
        rows.append({"run": label, "tts_vehh": round(rec["tts"], 2), "max_queue_veh": round(rec["max_queue"], 1),
                     "wall_s": round(time.perf_counter() - t0, 1)})
        print(json.dumps(rows[-1]), flush=True)
        files.write_json(Path(args.out), {"machine": machine(), "runs": rows})  # after every row: a long run keeps what it has
    return 0


if __name__ == "__main__":
    sys.exit(main())
