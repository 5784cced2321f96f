"""The documentation's regression snapshot: a cheap subset of the numbers behind its results tables,
recomputed and compared with stored values (``tests/test_regression_snapshot.py`` runs it in CI).

    python scripts/regression_snapshot.py            # compare with the stored values (exit 1 on a change)
    python scripts/regression_snapshot.py --write    # refresh them after an intended change of the numbers

The subset: the classical controllers on test days 0-4 of ``nominal`` and ``lane-drop`` (the
Results table's rows), three of them on METANET (the METANET table), Hegyi's benchmark without
control, and the headline's policies on ``nominal`` (HERO, the tuned controllers, ``mpc`` and the
shipped ``ppo`` on days 0-2, the ``oracle`` on days 0-1). Per run: TTS (veh h), TTD (veh km), the
largest ramp queue (veh), breakdowns. A change that moves any of them by more than 1e-9 relative
fails; on a machine other than the one that stored the snapshot (its ``machine``), a learned
policy's float32 actions and a search's path (mpc, oracle) may move more (:data:`LOOSE`). If the change was meant
(a plant recalibration, a new breakdown model), refresh the snapshot with ``--write`` and re-run
the results tables of docs/ (``python scripts/readme_tables.py --write``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STORED = ROOT / "tests" / "fixtures" / "readme_snapshot.json"
CLASSICAL = ("no-metering", "fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip")
#: (plant, scenario, policies, seeds)
CASES = (
    ("ctm", "nominal", CLASSICAL, range(5)),
    ("ctm", "lane-drop", CLASSICAL, range(5)),
    ("metanet", "nominal", ("no-metering", "alinea", "ip"), range(5)),
    ("metanet", "hegyi2005", ("no-metering",), range(1)),
    ("ctm", "nominal", ("hero", "alinea-tuned", "pi-alinea-tuned", "ip-tuned", "hero-tuned", "mpc", "ppo"), range(3)),
    ("ctm", "nominal", ("oracle",), range(2)),
)
FIELDS = ("tts", "ttd", "max_queue", "breakdowns")
RTOL = 1e-9
#: Relative tolerances on another machine where a run may move more than :data:`RTOL`: a float32
#: network's actions (measured up to 9.2e-4 of TTS, docs/references_and_score.md) and a search's
#: path (mpc's and the oracle's CMA-ES draw through LAPACK's eigenvectors, whose kernel OpenBLAS
#: picks by CPU: docs/vsl.md). Per policy: the tolerance and the fields compared. A search that took
#: another path ends at another near-optimal plan: its objective (TTS) and TTD stay within the
#: tolerance, but not a plan's largest queue (mpc, nominal day 2, on a Zen 5 against the machine that
#: stored the snapshot: TTS -1.1e-4, largest queue +10 %) nor its breakdown count.
LOOSE = {"ppo": (1e-2, ("tts", "ttd", "max_queue")), "mpc": (1e-2, ("tts", "ttd")), "oracle": (1e-2, ("tts", "ttd"))}


def compute() -> dict[str, dict[str, float]]:
    """``plant/scenario/policy/seed`` -> the run's :data:`FIELDS`, from agents.rollout's records."""
    sys.path.insert(0, str(ROOT))
    from agents.registry import resolve_policy
    from agents.rollout import RunSpec, run_policy

    values = {}
    for plant, scenario, policies, seeds in CASES:
        for name in policies:
            records, _ = run_policy(resolve_policy(name, scenario), RunSpec.of_scenario(scenario, plant=plant), list(seeds))
            for r in records:
                values[f"{plant}/{scenario}/{name}/{r['seed']}"] = {k: float(r[k]) for k in FIELDS}
    return values


def differences(now: dict, stored: dict, same_machine: bool = True) -> list[str]:
    """One line per run or field that is missing or differs by more than :data:`RTOL` (relative;
    :data:`LOOSE` for its policy, on its fields only, when not ``same_machine``)."""
    lines = [f"{key}: missing now" for key in sorted(set(stored) - set(now))]
    lines += [f"{key}: not in the snapshot" for key in sorted(set(now) - set(stored))]
    for key in sorted(set(now) & set(stored)):
        rtol, fields = (RTOL, FIELDS) if same_machine else LOOSE.get(key.split("/")[2], (RTOL, FIELDS))
        for f in fields:
            a, b = now[key][f], stored[key].get(f, math.nan)
            if not math.isclose(a, b, rel_tol=rtol, abs_tol=RTOL):
                lines.append(f"{key} {f}: {a!r} now, {b!r} stored")
    return lines


def machine() -> dict[str, str]:
    """This machine (:func:`ramp_env.road.provenance.machine`)."""
    sys.path.insert(0, str(ROOT))
    from ramp_env.road.provenance import machine as this

    return this()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help=f"store the values computed now in {STORED.relative_to(ROOT)}")
    args = ap.parse_args()
    now = compute()
    if args.write:
        from agents.files import write_text  # sys.path holds ROOT since compute()

        write_text(STORED, json.dumps({"machine": machine(), "runs": now}, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(now)} runs to {STORED}")
        return 0
    stored = json.loads(STORED.read_text())
    diff = differences(now, stored["runs"], stored["machine"] == machine())
    print("\n".join(diff) if diff else f"regression snapshot: {len(now)} runs as stored")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
