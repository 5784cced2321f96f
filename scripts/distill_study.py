"""Issue 36's privileged-teacher route, measured: the stochastic plan distilled into a causal policy.

Trains :mod:`agents.distill`'s student on training days (the teacher's plans are computed there,
resumably, under ``--plans``), then runs it, the task's best classical controller (the protocol
study's, ``docs/protocol_study.json``) and dark signals on validation days 100-111 x draws 0-15
(the study's cases) and prints the paired TTS differences (% of dark signals' TTS, mean and 95 %
t-interval over days) beside the study's causal room.

    python scripts/distill_study.py --task rain --days 1000-1039 --base pi-alinea-tuned --out results/distill/rain
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.distill import DistillParams, distilled_policy, train
from agents.evaluation import run_task
from agents.protocol.stochastic_plan import cases
from agents.seeds import parse_seeds
from agents.statistics import mean_ci

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "docs" / "protocol_study.json"
DAYS, DRAWS = list(range(100, 112)), list(range(16))


def evaluate(task: str, folder: Path) -> dict:
    """The student against the study's best classical controller and dark signals on the study's cases."""
    row = json.loads(STUDY.read_text())["tasks"][task]
    best = row["best_classical"]
    seeds, draws = cases(DAYS, DRAWS)
    per_day = {}
    for name, policy in ((best, best), ("no-metering", "no-metering"), ("distilled-plan", distilled_policy(folder))):
        tts = [r["tts"] for r in run_task(policy, task, seeds, draws=draws)[0]]
        per_day[name] = np.asarray(tts).reshape(len(DAYS), len(DRAWS)).mean(1)
    dark = per_day["no-metering"].mean()
    gain = lambda a, b: mean_ci(list(100 * (per_day[a] - per_day[b]) / dark))  # noqa: E731
    return {"task": task, "best_classical": best, "student_vs_best_pct": gain(best, "distilled-plan"),
            "student_vs_dark_pct": gain("no-metering", "distilled-plan"),
            "study_causal_room_pct": [row["causal_room_pct"], row["causal_room_pct_ci95"]]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--days", default="1000-1039", help="training days of the teacher's plans (default %(default)s)")
    ap.add_argument("--base", default=None, help="a classical controller the student corrects (default: none)")
    ap.add_argument("--out", type=Path, required=True, help="the student's folder")
    ap.add_argument("--plans", type=Path, default=None, help="the teacher's plans (default <out>/plans)")
    args = ap.parse_args(argv)
    train(args.task, parse_seeds(args.days), args.out, DistillParams(base=args.base), plans_folder=args.plans)
    result = evaluate(args.task, args.out)
    (args.out / "validation.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
