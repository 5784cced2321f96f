"""Issue 25's measurement: ``nominal`` and ``lane-drop`` with and without variable speed limits on
validation days (default 100-119), every policy paired with dark signals (no-metering) and the VSL
runs paired with the same policy without VSL. Writes one JSON file of records and prints a
Markdown table. Usage: python scripts/vsl_validation.py OUT.json [--seeds 100-119] [--policies ...]"""

from __future__ import annotations

import argparse
import json
import time

from agents.registry import resolve_policy
from agents.rollout import RunSpec, run_policy
from agents.seeds import parse_seeds
from agents.statistics import paired_difference

#: label: (policy, vsl)
RUNS = {"no-metering": ("no-metering", False), "alinea": ("alinea", False), "hero": ("hero", False),
        "alinea+mtfc": ("alinea+mtfc", True), "hero+mtfc": ("hero+mtfc", True),
        "mpc": ("mpc", False), "mpc+vsl": ("mpc", True), "oracle": ("oracle", False), "oracle+vsl": ("oracle", True)}
#: Each VSL run and the run without speed limits it is paired with.
PAIRS = {"alinea+mtfc": "alinea", "hero+mtfc": "hero", "mpc+vsl": "mpc", "oracle+vsl": "oracle"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seeds", default="100-119")
    ap.add_argument("--scenarios", default="nominal,lane-drop")
    ap.add_argument("--policies", default=",".join(RUNS))
    args = ap.parse_args()
    seeds = parse_seeds(args.seeds)
    records = []
    for scenario in args.scenarios.split(","):
        for label in args.policies.split(","):
            name, vsl = RUNS[label]
            t0 = time.perf_counter()
            recs, _ = run_policy(resolve_policy(name, scenario), RunSpec.of_scenario(scenario, vsl=vsl), seeds)
            for r in recs:
                r["policy"] = label
            records += recs
            print(f"{scenario} {label}: {time.perf_counter() - t0:.0f} s", flush=True)
            with open(args.out, "w") as fh:
                json.dump(records, fh)
    print(f"\nValidation days {args.seeds}; TTS change in veh h (paired mean +- 95 % CI; negative = less time spent)\n")
    print("| scenario | policy | TTS (veh h) | vs no-metering | vs the same without VSL |\n|---|---|---|---|---|")
    for scenario in args.scenarios.split(","):
        for label in args.policies.split(","):
            d, ci, a, _ = paired_difference(records, scenario, label, "no-metering")
            pair = "—"
            if label in PAIRS and PAIRS[label] in args.policies.split(","):
                dv, civ, _, _ = paired_difference(records, scenario, label, PAIRS[label])
                pair = f"{dv:+.1f} ± {civ:.1f}"
            print(f"| {scenario} | {label} | {a:.1f} | {d:+.1f} ± {ci:.1f} | {pair} |")


if __name__ == "__main__":
    main()
