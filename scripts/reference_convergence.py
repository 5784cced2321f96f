"""Gain of the best known plan over dark signals vs the search's budget, on VALIDATION days only.

    python scripts/reference_convergence.py --tasks nominal,heavy,incident --days 100-109 --seeds 8 --no-old

Per task: every shipped causal policy (the reference's fixed warm-start set) runs once on the days;
then the search plans every day from those warm starts: the old boundary handling on one seed, and
:data:`agents.protocol.references.SETUP`'s search on ``--seeds`` seeds, whose first 1, 2, 4 seeds are the
budgets x1, x2, x4 of the curve (mean gain over dark signals in the search's objective, TTS +
storage penalty; the full search's plan is also replayed in the env for its TTS gain). ``--out`` (JSON) holds every number, ``--figure`` the curve.
Design only: test days 0-99 are refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents import seeds as seed_ranges  # noqa: E402
from agents.actors import plan_of  # noqa: E402
from agents.evaluation import run_task  # noqa: E402
from agents.protocol.references import SETUP, best_known_plan, replay_policy, shipped_policies, task_policy  # noqa: E402
from baselines.oracle import OracleParams  # noqa: E402
from ramp_env.suite import get_task, task_names  # noqa: E402


def variants(seeds: int, old: bool = True) -> dict[str, OracleParams]:
    """The searches compared: the old boundary handling (clip and penalty, mean in the box's corner
    where dark signals are the best warm start) on one seed, and the shipped one on ``seeds`` seeds,
    whose first 1, 2, 4, ... seeds give the budgets x1, x2, x4, ... (the per-day minimum over them,
    as the reference keeps it)."""
    base = dataclasses.replace(SETUP.search, seeds=1)
    out = {"old (penalty, no margin)": dataclasses.replace(base, boundary="penalty", start_margin=0.0)} if old else {}
    return {**out, "shipped": dataclasses.replace(base, seeds=seeds)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default="nominal,heavy")
    ap.add_argument("--days", default="100-109", help="validation days (>= 100)")
    ap.add_argument("--seeds", type=int, default=4, help="search seeds of the shipped search (budgets x1 ... x seeds)")
    ap.add_argument("--no-old", action="store_true", help="skip the old boundary handling's search")
    ap.add_argument("--out", default="results/reference_convergence.json",
                    help="the numbers (JSON; docs/reference_convergence.json is the shipped one)")
    ap.add_argument("--figure", default="results/reference_convergence.png",
                    help="the curve (docs/figures/reference_convergence.png is the shipped one)")
    args = ap.parse_args()
    days = seed_ranges.parse_seeds(args.days)
    if min(days) < 100:
        raise SystemExit("design on validation days (>= 100) only")
    results: dict = {"days": days, "base_search": dataclasses.asdict(SETUP.search), "tasks": {}}
    for name in task_names(args.tasks):
        task = get_task(name)
        warm, tts = {}, {}
        for p in shipped_policies(task):
            t0 = time.perf_counter()
            recs, trace = run_task(task_policy(p, task), task, days, trace=True)
            warm[p] = np.swapaxes(trace["green_s"], 0, 1)
            tts[p] = [r["tts"] for r in recs]
            print(f"{name}: {p} {np.mean(tts[p]):.1f} veh h ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
        dark = np.array(tts["no-metering"])
        best_warm = np.min(np.array(list(tts.values())), axis=0)
        rows = []
        for label, params in variants(args.seeds, not args.no_old).items():
            res = best_known_plan(task, days, warm, params)
            ref = run_task(replay_policy(plan_of(res)), task, days)[0]
            ref_tts = np.array([r["tts"] for r in ref])
            dark_obj = res.warm_objective["no-metering"]
            per_seed = res.extra["seed_objective"]
            budgets = [k for k in (1, 2, 4, 8, 16) if k <= params.seeds]
            per_run = params.search_evaluations // params.seeds
            row = {"variant": label, "evaluations_per_day": params.search_evaluations + len(warm), "wall_s": res.wall_s,
                   "gain_pct": float(100 * (dark - ref_tts).mean() / dark.mean()), "per_day_tts": ref_tts.tolist(),
                   "from_search": sum(s == "cma-es" for s in res.source),
                   "curve": [{"seeds": k, "evaluations_per_day": k * per_run + len(warm),
                              "objective_gain_pct": float(100 * (dark_obj - per_seed[:, :k].min(1)).mean() / dark_obj.mean())}
                             for k in budgets],
                   "seed_spread_vehh": float((per_seed.max(1) - per_seed.min(1)).max())}
            rows.append(row)
            print(f"{name}: {label}: gain {row['gain_pct']:.2f} % ({row['evaluations_per_day']} evals/day, "
                  f"{res.wall_s:.0f} s); curve {[(c['seeds'], round(c['objective_gain_pct'], 2)) for c in row['curve']]}",
                  file=sys.stderr, flush=True)
        results["tasks"][name] = {"dark_tts": dark.tolist(), "policy_gain_pct": {
            p: float(100 * (dark - np.array(v)).mean() / dark.mean()) for p, v in tts.items()},
            "best_warm_gain_pct": float(100 * (dark - best_warm).mean() / dark.mean()), "variants": rows}
        write(results, Path(args.out), Path(args.figure))  # after every task: a long run keeps what it has
    return 0


def write(results: dict, out: Path, figure: Path) -> None:
    """The numbers (JSON) and the figure."""
    for path in (out, figure):
        path.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    plot(results, figure)


def plot(results: dict, path: Path) -> None:
    """Mean gain in the search's objective (%) vs evaluations per day, one line per task over the
    shipped search's seed budgets, the old boundary handling as a cross, the best shipped policy's mean
    TTS gain dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.0, 4.0))
    for i, (name, t) in enumerate(results["tasks"].items()):
        color = f"C{i}"
        shipped = next(r for r in t["variants"] if r["variant"] == "shipped")
        curve = shipped["curve"]
        ax.plot([c["evaluations_per_day"] for c in curve], [c["objective_gain_pct"] for c in curve], "o-", color=color,
                label=f"{name}: shipped search, {', '.join(str(c['seeds']) for c in curve)} seeds")
        best = max(t["policy_gain_pct"], key=t["policy_gain_pct"].get)
        ax.axhline(t["policy_gain_pct"][best], color=color, ls="--", lw=0.8, label=f"{name}: best shipped policy ({best})")
        for old in (r for r in t["variants"] if r["variant"] != "shipped"):
            ax.plot(old["curve"][0]["evaluations_per_day"], old["curve"][0]["objective_gain_pct"], "x", color=color, ms=9,
                    label=f"{name}: old boundary handling, 1 seed")
    shipped_budget = SETUP.search.search_evaluations + len(next(iter(results["tasks"].values()))["policy_gain_pct"])
    ax.axvline(shipped_budget, color="0.4", lw=0.8, ls=":", label=f"the shipped references' budget ({SETUP.search.seeds} seeds)")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("candidate plans evaluated per day")
    ax.set_ylabel("mean gain over dark signals (% of their objective)")
    days = results["days"] if isinstance(results["days"], str) else seed_ranges.format_seeds(results["days"])
    ax.set_title(f"Best known plan vs search budget (validation days {days})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
