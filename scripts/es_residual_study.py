"""The CMA-ES linear residuals (``ramp-env train-es``) against their base controllers on validation
cases their selection did not use: per task the paired TTS difference (% of dark signals' TTS, each
day's draws averaged first, mean and 95 % t half-width over days), the search's cost and its pick.

    python scripts/es_residual_study.py --runs runs/es --days 140-179 --draws 1-4 --out results/es_study

Writes ``study.json`` and ``study.md`` into ``--out`` (atomically); validation days only.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents import files
from agents.evaluation import run_task
from agents.registry import model_policy
from agents.seeds import VALIDATION, format_seeds, parse_seeds
from agents.statistics import mean_ci


def per_day(tts: list[float], n_days: int) -> np.ndarray:
    """Case TTS (days x draws, day-major) -> each day's mean over its draws."""
    return np.asarray(tts, dtype=float).reshape(n_days, -1).mean(axis=1)


def study(folder: Path, days: list[int], draws: list[int]) -> dict:
    """One search's row: its agent, base and dark signals on every (day, draw) case."""
    meta = json.loads((folder / "meta.json").read_text())
    task, base = meta["task"], meta["residual"]["base"]
    seeds = [d for d in days for _ in draws]
    cases = [k for _ in days for k in draws]
    tts = {name: per_day([r["tts"] for r in run_task(policy, task, seeds, draws=cases)[0]], len(days))
           for name, policy in (("agent", model_policy(folder, "es-residual")), ("base", base), ("dark", "no-metering"))}
    diff, half = mean_ci(100.0 * (tts["agent"] - tts["base"]) / tts["dark"])
    gain, gain_half = mean_ci(100.0 * (tts["dark"] - tts["base"]) / tts["dark"])
    v = meta["validations"]
    return {"task": task, "base": base, "generations": meta["es"]["generations"], "dimension": meta["es"]["dimension"],
            "popsize": meta["es"]["popsize"], "episodes": meta["episodes"], "wall_time_s": meta["wall_time_s"],
            "selected_generation": meta["selected"]["generation"],
            "selection_gain_pct": round(100.0 * (v[0]["tts_vehh"] - meta["selected"]["validation_tts_vehh"]) / v[0]["tts_vehh"], 3),
            "days": format_seeds(days), "draws": format_seeds(draws),
            "base_gain_vs_dark_pct": [round(gain, 3), round(gain_half, 3)],
            "agent_minus_base_pct_of_dark": [round(diff, 3), round(half, 3)],
            "agent_tts_vehh": round(float(tts["agent"].mean()), 1), "base_tts_vehh": round(float(tts["base"].mean()), 1)}


def markdown(rows: list[dict]) -> str:
    lines = ["| task | base | dimension × popsize | generations (picked) | search wall s | held-out: agent − base, % of dark TTS |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        d, h = r["agent_minus_base_pct_of_dark"]
        star = " *" if abs(d) > h else ""
        lines.append(f"| {r['task']} | {r['base']} | {r['dimension']} × {r['popsize']} | {r['generations']} "
                     f"({r['selected_generation']}) | {r['wall_time_s']:.0f} | {d:+.2f} ± {h:.2f}{star} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/es", help="folder of train-es model folders (one per task)")
    p.add_argument("--tasks", default=None, help="comma-separated tasks (default: every folder in --runs)")
    p.add_argument("--days", default="140-179", help="validation days not used by the selection")
    p.add_argument("--draws", default="1-4")
    p.add_argument("--out", required=True)
    args = p.parse_args()
    days, draws = parse_seeds(args.days, "--days"), parse_seeds(args.draws, "--draws")
    if any(d not in VALIDATION for d in days):
        raise SystemExit(f"--days: validation days only ({VALIDATION.start}-{VALIDATION.stop - 1})")
    runs = Path(args.runs)
    names = args.tasks.split(",") if args.tasks else sorted(q.name for q in runs.iterdir() if (q / "meta.json").is_file())
    rows = []
    for name in names:
        rows.append(study(runs / name, days, draws))
        print(json.dumps(rows[-1]))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files.write_text(out / "study.json", json.dumps(rows, indent=1))
    files.write_text(out / "study.md", markdown(rows))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
