"""Gain of score version 2's stochastic plan over dark signals vs its search budget (validation days only).

    python scripts/plan_convergence.py --tasks nominal,corridor,nominal-vsl --days 100-105 --seeds 4

Per task, the stochastic plan's search (:data:`agents.protocol.stochastic_plan.SEARCH`, 1 600 candidate
plans a day, each run on the 8 plan draws) is run on ``--seeds`` independent search seeds at once;
the first 1, 2, 4, ... of them are the budgets x1 (the shipped one), x2, x4 (the per-day best
sample-average objective over those seeds, as a search with more seeds keeps it). The gain is the
mean over days of (dark signals' objective - the plan's) as % of dark signals' mean objective, both
on the plan draws (TTS + the storage penalty, veh h). The issue's criterion: x1 within 0.5 points of
x2. ``--optimizer pycma`` runs the same search with pycma's CMA-ES in place of the project's
(:data:`baselines.oracle.OPTIMIZERS`; the same population, generations, restarts and start), for
the comparison at equal budget; its wall time is recorded beside. ``--out`` (JSON) holds every
number and ``--figure`` draws the curves. Test days are refused.

    python scripts/plan_convergence.py --tasks nominal --days 100-105 --seeds 2 --optimizer pycma
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from agents import files
from agents.protocol.stochastic_plan import SEARCH, plan_days
from agents.seeds import VALIDATION, parse_seeds
from ramp_env.suite import get_task, task_names

ROOT = Path(__file__).resolve().parents[1]
DARK = "no-metering"


def convergence(name: str, days: list[int], seeds: int, optimizer: str = "cmaes") -> dict:
    """The budget curve of one task: per budget (search seeds), the mean gain over dark signals (%)."""
    t0 = time.perf_counter()
    _, result = plan_days(get_task(name), days, dataclasses.replace(SEARCH, seeds=seeds), optimizer=optimizer)
    dark = np.mean([v for k, v in result.warm_objective.items() if k.startswith(f"{DARK}@")], axis=0)
    per_seed = np.asarray(result.extra["seed_objective"])  # (days, seeds) veh h
    budgets = [k for k in (1, 2, 4, 8, 16) if k <= seeds]
    gains = [float(100 * np.mean(dark - per_seed[:, :k].min(1)) / dark.mean()) for k in budgets]
    return {"task": name, "optimizer": optimizer, "days": days, "search": dataclasses.asdict(SEARCH), "seeds": seeds,
            "budgets": budgets, "search_wall_s": round(result.wall_s, 1),
            "plans_per_day": [k * SEARCH.search_evaluations for k in budgets], "gain_pct": gains,
            "dark_objective_vehh": dark.tolist(), "seed_objective_vehh": per_seed.tolist(),
            "wall_s": round(time.perf_counter() - t0, 1)}


TABLE_START, TABLE_END = "<!-- plan-convergence: table -->\n", "<!-- /plan-convergence -->"


def table(results: list[dict]) -> str:
    """Markdown: per task and search, the gain at each budget, x1 -> x2, and the search's wall time."""
    width = max(len(r["budgets"]) for r in results)
    head = " | ".join(f"x{k}" for k in (1, 2, 4, 8, 16)[:width])
    lines = [f"| task | search | {head} | x1 → x2 (points) | search wall (s, 2 cores) |",
             "|---|---|" + "---|" * width + "---|---|"]
    for r in results:
        cells = [f"{g:.2f} %" for g in r["gain_pct"]] + ["—"] * (width - len(r["gain_pct"]))
        step = f"{r['gain_pct'][1] - r['gain_pct'][0]:+.2f}" if len(r["gain_pct"]) > 1 else "—"
        lines.append(f"| {r['task']} | {r['optimizer']} | {' | '.join(cells)} | {step} | {r['search_wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


def figure(results: list[dict], path: Path) -> None:
    """Gain vs candidate plans per day, one line per task, a log-2 axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for r in results:
        label = r["task"] + ("" if r["optimizer"] == "cmaes" else f" ({r['optimizer']})")
        ax.plot(r["plans_per_day"], r["gain_pct"], marker="o", ls="-" if r["optimizer"] == "cmaes" else "--", label=label)
    ax.set_xscale("log", base=2)
    ticks = sorted({n for r in results for n in r["plans_per_day"]})
    ax.set_xticks(ticks, [f"{n:,} (x{n // SEARCH.search_evaluations})" for n in ticks])
    ax.minorticks_off()
    ax.axvline(SEARCH.search_evaluations, color="0.6", ls=":", lw=1)
    ax.set_xlabel("candidate plans per day, each on 8 plan draws (shipped search: dotted)")
    ax.set_ylabel("plan's gain over dark signals, % of dark objective")
    days = results[0]["days"]
    ax.set_title(f"Stochastic plan vs search budget (validation days {days[0]}-{days[-1]})")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="nominal,corridor,nominal-vsl")
    ap.add_argument("--days", default="100-105", help="validation days (default %(default)s)")
    ap.add_argument("--seeds", type=int, default=4, help="search seeds (budgets x1 ... x seeds; default %(default)s)")
    ap.add_argument("--optimizer", default="cmaes", help="the search's CMA-ES: cmaes (the project's) or pycma")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "plan_convergence.json")
    ap.add_argument("--figure", type=Path, default=ROOT / "results" / "plan_convergence.png")
    args = ap.parse_args(argv)
    days = parse_seeds(args.days, "--days")
    if any(d not in VALIDATION for d in days):
        raise SystemExit(f"--days: validation days ({VALIDATION.start}-{VALIDATION.stop - 1}) only")
    done = json.loads(args.out.read_text())["tasks"] if args.out.is_file() else {}
    for name in task_names(args.tasks):
        key = name if args.optimizer == "cmaes" else f"{name} ({args.optimizer})"
        if key not in done or done[key]["days"] != days or done[key]["seeds"] != args.seeds:
            done[key] = convergence(name, days, args.seeds, args.optimizer)
            files.write_json(args.out, {"tasks": done})
        r = done[key]
        print(json.dumps({k: r[k] for k in ("task", "optimizer", "budgets", "plans_per_day", "gain_pct", "search_wall_s")}),
              flush=True)
    figure(list(done.values()), args.figure)
    print(table(list(done.values())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
