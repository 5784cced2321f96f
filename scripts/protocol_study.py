"""The validation-day study that sizes and freezes score version 2's protocol (docs/protocol.md).

On validation days only (seeds 100-199, never a test day), per suite task and (day, draw) case:
the stochastic plan (:mod:`agents.stochastic_plan`), every classical controller, and ``ppo``
where a model ships. Writes the per-case TTS (veh h) and what the protocol takes from them to
``--out`` (default ``results/protocol_study.json``; the shipped ``docs/protocol_study.json`` only
with ``--write``):

- per task: the best causal classical controller (lowest mean TTS), the stochastic plan's room
  over dark signals (% of dark TTS, days-resampled bootstrap 95 % CI) and against the best
  classical controller (the causal room, paired), and whether the task is scored as a share
  (room's CI wholly above :data:`ramp_env.suite.DO_NO_HARM_ROOM_PCT`) or as do-no-harm;
- on ``nominal``: the variance components (between days, within a day) of the paired TTS
  difference hero-tuned - ppo and of hero-tuned's score, and the 95 % CI half-widths they give
  for n test days x m draws, against the targets (0.3 % of dark TTS; 0.05).

Resumes by day (checkpoints under ``<raw>/<task>.days/``).

    python scripts/protocol_study.py                      # every task, the days below
    python scripts/protocol_study.py --tasks nominal --write
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from agents import files
from agents.evaluation import t_quantile_975
from agents.references import task_policy
from agents.score import bootstrap_ci
from agents.seeds import format_seeds, parse_seeds
from agents.stochastic_plan import PLAN_DRAWS, SEARCH, STOCHASTIC_PLAN, compute, load, warm_policies
from ramp_env.suite import DO_NO_HARM_ROOM_PCT, TASKS, get_task

DARK = "no-metering"
#: Validation days per task: nominal sizes the grid (more days), the other tasks decide their scoring.
DAYS = {"nominal": "100-139"}
OTHER_DAYS = "100-111"
DRAWS = 16
SHIPPED = Path("docs/protocol_study.json")
#: The targets of the sizing (issue 32): paired difference half-width, % of dark TTS, and score half-width.
TARGET_DIFF_PCT, TARGET_SCORE = 0.3, 0.05
#: The grid sizes the sizing considers.
SIZES_DAYS = (10, 20, 30, 40, 50, 60, 80, 100)
SIZES_DRAWS = (4, 8, 16, 32)


def matrix(data: dict, policy: str) -> np.ndarray:
    """TTS (veh h) of ``policy``, (days, draws), from grid data."""
    at = {(r["seed"], r["draw"]): r["tts"] for r in data["records"] if r["policy"] == policy}
    return np.array([[at[(d, k)] for k in data["draws"]] for d in data["days"]])


def components(z: np.ndarray) -> tuple[float, float]:
    """Variance components of a (days, draws) sample: between days (of the true day means) and within a day."""
    m = z.shape[1]
    within = float(z.var(axis=1, ddof=1).mean())
    between = max(float(z.mean(axis=1).var(ddof=1)) - within / m, 0.0)
    return between, within


def half_width(between: float, within: float, n: int, m: int) -> float:
    """95 % CI half-width of the grand mean over n days x m draws (t with n - 1 degrees of freedom)."""
    return t_quantile_975(n - 1) * math.sqrt(between / n + within / (n * m))


def sizing(tts: dict[str, np.ndarray]) -> dict:
    """Nominal's variance components and half-widths, per (days, draws), of the paired difference
    hero-tuned - ppo (% of dark TTS) and of hero-tuned's score (delta method)."""
    dark, hero, ppo, plan = tts[DARK], tts["hero-tuned"], tts["ppo"], tts[STOCHASTIC_PLAN]
    dark_mean = float(dark.mean())
    diff = 100.0 * (hero - ppo) / dark_mean
    gain = float((dark - plan).mean())
    score = float((dark - hero).mean()) / gain
    z = ((dark - hero) - score * (dark - plan)) / gain  # the score's linearisation
    out = {"dark_tts": dark_mean, "hero_minus_ppo_pct": float(diff.mean()), "hero_score": score, "table": []}
    for label, sample in (("diff", diff), ("score", z)):
        out[f"{label}_between"], out[f"{label}_within"] = components(sample)
    for n in SIZES_DAYS:
        for m in SIZES_DRAWS:
            hw_d = half_width(out["diff_between"], out["diff_within"], n, m)
            hw_s = half_width(out["score_between"], out["score_within"], n, m)
            out["table"].append({"days": n, "draws": m, "diff_half_width_pct": hw_d, "score_half_width": hw_s,
                                 "meets": bool(hw_d <= TARGET_DIFF_PCT and hw_s <= TARGET_SCORE)})
    return out


def summary(task: str, data: dict) -> dict:
    """One task's decisions from its validation grid."""
    policies = [p for p in [*data["policies"], STOCHASTIC_PLAN]]
    tts = {p: matrix(data, p) for p in policies}
    dark = tts[DARK]
    day = {p: v.mean(axis=1) for p, v in tts.items()}
    n = dark.shape[0]
    classical = [p for p in warm_policies(get_task(task)) if p != DARK]
    best = min(classical, key=lambda p: float(tts[p].mean()))

    def pct(a: str, b: str) -> tuple[float, tuple[float, float]]:  # mean(b - a) as % of dark TTS: a's gain over b
        value = float(100.0 * (day[b] - day[a]).mean() / day[DARK].mean())
        ci = bootstrap_ci(lambda i: 100.0 * (day[b][i] - day[a][i]).mean(1) / day[DARK][i].mean(1), n)
        return value, ci

    room, room_ci = pct(STOCHASTIC_PLAN, DARK)
    causal, causal_ci = pct(STOCHASTIC_PLAN, best)
    best_gain, best_gain_ci = pct(best, DARK)
    return {"task": task, "days": format_seeds(data["days"]), "draws": len(data["draws"]),
            "mean_tts": {p: float(v.mean()) for p, v in tts.items()},
            "best_classical": best, "best_classical_gain_pct": best_gain, "best_classical_gain_pct_ci95": best_gain_ci,
            "plan_room_pct": room, "plan_room_pct_ci95": room_ci,
            "causal_room_pct": causal, "causal_room_pct_ci95": causal_ci,
            "scored_as": "share" if room_ci[0] >= DO_NO_HARM_ROOM_PCT else "do-no-harm",
            "wall_s": data["wall_s"], "tts": {p: v.round(6).tolist() for p, v in tts.items()},
            **({"sizing": sizing(tts)} if "ppo" in tts and task == "nominal" else {})}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="all", help="comma-separated suite tasks (default all)")
    ap.add_argument("--raw", type=Path, default=Path("results/protocol_study"), help="per-task grids and day checkpoints")
    ap.add_argument("--out", type=Path, default=Path("results/protocol_study.json"))
    ap.add_argument("--write", action="store_true", help=f"also write the shipped {SHIPPED}")
    args = ap.parse_args(argv)
    names = list(TASKS) if args.tasks == "all" else [t.strip() for t in args.tasks.split(",")]
    for name in names:
        extra = []
        try:
            task_policy("ppo", get_task(name))
            extra = ["ppo"]
        except ValueError:
            pass
        days = parse_seeds(DAYS.get(name, OTHER_DAYS))
        if any(d < 100 or d >= 200 for d in days):
            raise SystemExit("the protocol study runs on validation days (100-199) only")
        compute([name], days, list(range(DRAWS)), out=args.raw, extra=extra, progress=print)
    done = [n for n in TASKS if (args.raw / f"{n}.json").is_file()]
    result = {"plan_draws": list(PLAN_DRAWS), "search": SEARCH.__dict__, "draws": DRAWS,
              "do_no_harm_room_pct": DO_NO_HARM_ROOM_PCT, "targets": {"diff_pct": TARGET_DIFF_PCT, "score": TARGET_SCORE},
              "tasks": {n: summary(n, load(n, args.raw)[0]) for n in done}}
    files.write_json(args.out, result)
    if args.write:
        files.write_json(SHIPPED, result)
    for n, row in result["tasks"].items():
        print(f"{n:16s} best {row['best_classical']:16s} room {row['plan_room_pct']:6.2f} % {row['plan_room_pct_ci95']} "
              f"causal {row['causal_room_pct']:6.2f} % {row['causal_room_pct_ci95']} -> {row['scored_as']}")


if __name__ == "__main__":
    main()
