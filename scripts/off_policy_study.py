"""Issue 36's off-policy route, measured: SAC and TD3 model folders against ``hero-tuned`` and the
shipped PPO agents on validation days (never test days).

    python scripts/off_policy_study.py --task nominal --runs runs/offpolicy/nominal-sac,runs/offpolicy/nominal-sac-residual

Runs dark signals, ``hero-tuned``, ``ppo``, ``ppo-residual`` (where they ship for the task) and each
run's selected model (its ``model.zip``; ``best/`` of a run stopped early) on validation days
100-119 (:func:`agents.evaluation.run_all`) and prints per policy its mean TTS and the paired
difference against ``hero-tuned`` over the same days (:func:`agents.statistics.paired_difference`)
as % of dark signals' mean TTS with its 95 % t half-width, how far its greens are from
``hero-tuned``'s (mean absolute difference, s, over ramps, cycles and days), and each run's algorithm,
timesteps, wall time and selected step; ``--out`` also writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.evaluation import run_all
from agents.model_folder import read_meta
from agents.registry import agent_kinds
from agents.rollout import RunSpec
from agents.seeds import VALIDATION
from agents.statistics import paired_difference

DAYS = list(VALIDATION[:20])
DARK, COMPARISON = "no-metering", "hero-tuned"


def model_of(run: Path) -> Path:
    """The model folder a run is scored by: the run itself when finished, else its ``best/``."""
    return run if (run / "model.zip").is_file() else run / "best"


def study(task: str, runs: list[Path]) -> list[dict]:
    """One row per policy: mean TTS (veh h), the paired difference against :data:`COMPARISON` (% of
    dark signals' mean TTS, 95 % half-width), the mean absolute difference of its greens from
    :data:`COMPARISON`'s (s) and, for a run, its training facts."""
    spec = RunSpec.of_task(task)
    shipped = [n for n in ("ppo", "ppo-residual") if agent_kinds()[n].unavailable(spec.scenario, task) is None]
    names = [DARK, COMPARISON, *shipped, *(str(model_of(r)) for r in runs)]
    records, traces = run_all(names, [spec], DAYS, trace=True)
    greens = {name: traces[(spec.label, name)]["green_s"] for name in names}
    dark = paired_difference(records, spec.scenario, DARK, COMPARISON, task=task)[2]
    rows = []
    for name in names:
        d, ci, mean, _ = paired_difference(records, spec.scenario, name, COMPARISON, task=task)
        row = {"policy": name, "tts_vehh": round(mean, 1), "vs_hero_tuned_pct": round(100 * d / dark, 2),
               "vs_hero_tuned_pct_ci95": round(100 * ci / dark, 2),
               "green_diff_s": round(float(np.abs(greens[name] - greens[COMPARISON]).mean()), 2)}
        if Path(name).is_dir():
            meta, last = read_meta(Path(name)), read_meta(Path(name).parent / "last") if name.endswith("best") else {}
            row.update({"algo": meta["algo"], "residual": meta.get("residual", {}).get("base"),
                        "timesteps": last.get("timesteps", meta["timesteps"]),
                        "wall_time_s": last.get("wall_time_s", meta["wall_time_s"]),
                        "selected_step": meta.get("selected", {}).get("timestep", meta["timesteps"])})
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="nominal")
    ap.add_argument("--runs", required=True, help="comma-separated training runs (ramp-env train --out folders)")
    ap.add_argument("--out", type=Path, default=None, help="also write the rows here (JSON)")
    args = ap.parse_args(argv)
    rows = study(args.task, [Path(r) for r in args.runs.split(",")])
    print("| policy | algo | timesteps | wall s | selected at | TTS veh h | vs hero-tuned, % of dark TTS | "
          "mean abs green diff vs hero-tuned, s |\n|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['policy']} | {r.get('algo', '')}{' on ' + r['residual'] if r.get('residual') else ''} | "
              f"{r.get('timesteps', '')} | {r.get('wall_time_s', '')} | {r.get('selected_step', '')} | {r['tts_vehh']} | "
              f"{r['vs_hero_tuned_pct']:+.2f} ± {r['vs_hero_tuned_pct_ci95']:.2f} | {r['green_diff_s']:.2f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"task": args.task, "days": DAYS, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
