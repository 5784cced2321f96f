"""The CMA-ES linear residuals (``ramp-env train-es``) against their base controllers on validation
cases their selection did not use: per task the paired TTS difference (% of dark signals' TTS, each
day's draws averaged first, mean and 95 % t half-width over days), the search's cost and its pick.
With ``--shared FOLDER`` (``ramp-env train-es-shared``), the one shared head on each of ``--tasks``
(default: its training tasks and ``corridor``, which it never saw) against its base there.

    python scripts/es_residual_study.py --runs runs/es --days 140-179 --draws 1-4 --out results/es_study
    python scripts/es_residual_study.py --shared agents/models/shared-es --out results/es_shared_study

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


def paired(task: str, agent, base: str, days: list[int], draws: list[int]) -> dict:
    """The agent (a policy), its base and dark signals on every (day, draw) case of ``task``: the paired rows' figures."""
    seeds = [d for d in days for _ in draws]
    cases = [k for _ in days for k in draws]
    tts = {name: per_day([r["tts"] for r in run_task(policy, task, seeds, draws=cases)[0]], len(days))
           for name, policy in (("agent", agent), ("base", base), ("dark", "no-metering"))}
    diff, half = mean_ci(100.0 * (tts["agent"] - tts["base"]) / tts["dark"])
    gain, gain_half = mean_ci(100.0 * (tts["dark"] - tts["base"]) / tts["dark"])
    return {"task": task, "base": base, "days": format_seeds(days), "draws": format_seeds(draws),
            "base_gain_vs_dark_pct": [round(gain, 3), round(gain_half, 3)],
            "agent_minus_base_pct_of_dark": [round(diff, 3), round(half, 3)],
            "agent_tts_vehh": round(float(tts["agent"].mean()), 1), "base_tts_vehh": round(float(tts["base"].mean()), 1)}


def study(folder: Path, days: list[int], draws: list[int]) -> dict:
    """One search's row: its agent, base and dark signals on every (day, draw) case."""
    meta = json.loads((folder / "meta.json").read_text())
    row = paired(meta["task"], model_policy(folder, "es-residual"), meta["residual"]["base"], days, draws)
    v = meta["validations"]
    return {**row, "generations": meta["es"]["generations"], "dimension": meta["es"]["dimension"],
            "popsize": meta["es"]["popsize"], "episodes": meta["episodes"], "wall_time_s": meta["wall_time_s"],
            "selected_generation": meta["selected"]["generation"],
            "selection_gain_pct": round(100.0 * (v[0]["tts_vehh"] - meta["selected"]["validation_tts_vehh"]) / v[0]["tts_vehh"], 3)}


def shared_study(folder: Path, tasks: list[str], days: list[int], draws: list[int], against: str | None = None) -> list[dict]:
    """The shared head of ``folder`` on each of ``tasks`` against ``against`` (default its base):
    rows of :func:`paired`, each marked seen in training or not."""
    from agents.es_shared import shared_es_policy

    meta = json.loads((folder / "meta.json").read_text())
    policy = shared_es_policy(folder)
    return [{**paired(t, policy, against or meta["residual"]["base"], days, draws), "trained_on": t in meta["tasks"],
             "selected_generation": meta["selected"]["generation"]} for t in tasks]


def markdown(rows: list[dict]) -> str:
    lines = ["| task | base | dimension × popsize | generations (picked) | search wall s | held-out: agent − base, % of dark TTS |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        d, h = r["agent_minus_base_pct_of_dark"]
        star = " *" if abs(d) > h else ""
        lines.append(f"| {r['task']} | {r['base']} | {r['dimension']} × {r['popsize']} | {r['generations']} "
                     f"({r['selected_generation']}) | {r['wall_time_s']:.0f} | {d:+.2f} ± {h:.2f}{star} |")
    return "\n".join(lines) + "\n"


def shared_markdown(rows: list[dict]) -> str:
    lines = ["| task | seen in training | against | held-out: agent − it, % of dark TTS |", "|---|---|---|---|"]
    for r in rows:
        d, h = r["agent_minus_base_pct_of_dark"]
        lines.append(f"| {r['task']} | {'yes' if r['trained_on'] else 'no (zero-shot)'} | {r['base']} | "
                     f"{d:+.2f} ± {h:.2f}{' *' if abs(d) > h else ''} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/es", help="folder of train-es model folders (one per task)")
    p.add_argument("--tasks", default=None, help="comma-separated tasks (default: every folder in --runs; with "
                                                 "--shared, its training tasks and corridor)")
    p.add_argument("--shared", default=None, help="a train-es-shared folder: its one head on every task of --tasks")
    p.add_argument("--against", default=None, help="with --shared: the controller to pair with (default its base)")
    p.add_argument("--days", default="140-179", help="validation days not used by the selection")
    p.add_argument("--draws", default="1-4")
    p.add_argument("--out", required=True)
    args = p.parse_args()
    days, draws = parse_seeds(args.days, "--days"), parse_seeds(args.draws, "--draws")
    if any(d not in VALIDATION for d in days):
        raise SystemExit(f"--days: validation days only ({VALIDATION.start}-{VALIDATION.stop - 1})")
    if args.shared is not None:
        folder = Path(args.shared)
        tasks = args.tasks.split(",") if args.tasks else [*json.loads((folder / "meta.json").read_text())["tasks"], "corridor"]
        rows, table = shared_study(folder, tasks, days, draws, args.against), shared_markdown
    else:
        runs = Path(args.runs)
        names = args.tasks.split(",") if args.tasks else sorted(q.name for q in runs.iterdir() if (q / "meta.json").is_file())
        rows, table = [study(runs / name, days, draws) for name in names], markdown
    for row in rows:
        print(json.dumps(row))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files.write_text(out / "study.json", json.dumps(rows, indent=1))
    files.write_text(out / "study.md", table(rows))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
