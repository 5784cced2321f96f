"""How much of the causal room is foresight of the demand's minute-scale noise (validation days only).

Score version 2's "1", the stochastic plan, knows the day's demand (``agents.protocol.stochastic_plan``):
its scale, its peak shift and its per-cycle AR(1) noise (5 % sd, correlation 0.8 per 40 s cycle,
``ramp_env.road.scenarios.DemandVariation``), all drawn from the day's generator. No causal
controller can foresee that noise beyond a few cycles. This study reruns the protocol study's
comparison on the same validation days with the noise made part of the luck (the reset option
``scenario = {"variation": {"noise_source": "luck"}}``: each draw >= 1 brings its own noise, the
day keeps its scale, shift, forecast and calendar): the plan is then searched over the sampled
noise of its plan draws, like the breakdown flows, and every policy runs on draws 1-16 (draw 0
would be the day's own noise).

Per task: the mean TTS (veh h) of every classical controller, ``ppo`` where a model ships and the
plan over the (day, draw) cases, the best classical controller (lowest mean TTS), and the causal
room (best classical - plan, % of dark signals' TTS, days-resampled bootstrap 95 % CI), beside the
shipped study's (``docs/protocol_study.json``, the noise the day's). Resumes by task (one JSON per
task under ``--out``); ``--write`` ships the tasks done as ``docs/noise_study.json`` and rewrites
the table of ``docs/noise_study.md`` from it.

    python scripts/noise_study.py --tasks rain,snow           # ~4 min a task on 2 cores
    python scripts/noise_study.py --tasks rain,snow --table   # the Markdown table of what is done
    python scripts/noise_study.py --tasks rain,snow --table --write   # ... shipped
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from agents import files
from agents.evaluation import run_task
from agents.protocol.score import bootstrap_ci
from agents.protocol.stochastic_plan import cases, plan_days, replay_on_draws, warm_policies
from agents.registry import agent_kinds
from agents.seeds import format_seeds, parse_seeds
from ramp_env.suite import TASKS, get_task

NOISE_AS_LUCK = {"variation": {"noise_source": "luck"}}
DAYS, DRAWS = "100-111", "1-16"
DARK, PLAN = "no-metering", "stochastic-plan"
ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "docs" / "protocol_study.json"
NOISE_STUDY = ROOT / "docs" / "noise_study.json"
PAGE = ROOT / "docs" / "noise_study.md"
TABLE_START, TABLE_END = "<!-- noise-study: table -->\n", "<!-- /noise-study -->"


def study_task(name: str, days: list[int], draws: list[int]) -> dict:
    """The noise-as-luck comparison on one task (see the module docstring)."""
    task = get_task(name)
    seeds, case_draws = cases(days, draws)
    wall = {}
    t0 = time.perf_counter()
    plan, _ = plan_days(task, days, scenario_overrides=NOISE_AS_LUCK)
    wall[PLAN] = time.perf_counter() - t0
    policies = list(warm_policies(task))
    if agent_kinds()["ppo"].unavailable(task.scenario, name) is None:
        policies.append("ppo")
    tts = {}
    for policy in [*policies, PLAN]:
        t0 = time.perf_counter()
        runner = replay_on_draws(plan, len(draws)) if policy == PLAN else policy
        records, _ = run_task(runner, task, seeds, draws=case_draws, scenario_overrides=NOISE_AS_LUCK)
        tts[policy] = [r["tts"] for r in records]
        wall[policy] = wall.get(policy, 0.0) + time.perf_counter() - t0
    return {"task": name, "days": format_seeds(days), "draws": format_seeds(draws), "scenario_overrides": NOISE_AS_LUCK,
            "policies": policies, "tts": tts, "wall_s": {k: round(v, 1) for k, v in wall.items()}}


def summary(data: dict) -> dict:
    """The best classical controller and the causal room (% of dark TTS, bootstrap CI over days)."""
    n_days = len(parse_seeds(data["days"]))
    per_day = {k: np.asarray(v).reshape(n_days, -1).mean(1) for k, v in data["tts"].items()}
    classical = [p for p in data["policies"] if p != "ppo"]
    best = min(classical, key=lambda p: per_day[p].mean())
    dark = per_day[DARK].mean()
    ci = lambda x: list(bootstrap_ci(lambda idx: x[idx].mean(1), n_days))  # noqa: E731
    room = 100 * (per_day[best] - per_day[PLAN]) / dark
    out = {"best_classical": best, "causal_room_pct": float(room.mean()), "causal_room_pct_ci95": ci(room),
           "best_gain_pct": float(100 * (dark - per_day[best].mean()) / dark)}
    if "ppo" in per_day:
        ppo = 100 * (per_day[best] - per_day["ppo"]) / dark
        out.update(ppo_vs_best_pct=float(ppo.mean()), ppo_vs_best_pct_ci95=ci(ppo))
    return out


def table(results: list[dict]) -> str:
    """Markdown: per task, the shipped study's room beside the noise-as-luck room."""
    shipped = json.loads(SHIPPED.read_text())["tasks"]
    lines = ["| task | causal room, the noise the day's (protocol study) | best classical, noise as luck (gain vs dark) | causal room, noise as luck | ppo's gain over the best classical, noise as luck |",
             "|---|---|---|---|---|"]
    fmt = lambda m, ci: f"{m:+.2f} [{ci[0]:+.2f}, {ci[1]:+.2f}]"  # noqa: E731
    for data in results:
        s, old = summary(data), shipped[data["task"]]
        ppo = fmt(s["ppo_vs_best_pct"], s["ppo_vs_best_pct_ci95"]) if "ppo_vs_best_pct" in s else "—"
        lines.append(f"| {data['task']} | {fmt(old['causal_room_pct'], old['causal_room_pct_ci95'])} | "
                     f"{s['best_classical']} ({s['best_gain_pct']:.2f} % vs dark) | "
                     f"{fmt(s['causal_room_pct'], s['causal_room_pct_ci95'])} | {ppo} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", required=True, help=f"comma-separated suite tasks ({', '.join(TASKS)})")
    ap.add_argument("--days", default=DAYS, help="validation days (default %(default)s)")
    ap.add_argument("--draws", default=DRAWS, help="luck draws >= 1 (default %(default)s)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "noise_study", help="one JSON per task")
    ap.add_argument("--table", action="store_true", help="print the table of the tasks done, compute nothing")
    ap.add_argument("--write", action="store_true", help=f"ship the tasks done as {NOISE_STUDY.relative_to(ROOT)}")
    args = ap.parse_args(argv)
    names = [t for t in args.tasks.split(",") if t]
    unknown = [t for t in names if t not in TASKS]
    if unknown:
        raise SystemExit(f"--tasks: unknown {unknown}; valid: {list(TASKS)}")
    days, draws = parse_seeds(args.days, "--days"), parse_seeds(args.draws, "--draws")
    if any(d not in range(100, 200) for d in days) or 0 in draws:
        raise SystemExit("--days: validation days (100-199) only; --draws: luck draws >= 1 (draw 0 is the day's own noise)")
    done = []
    for name, data in files.resumed_by_name(names, args.out, lambda t: study_task(t, days, draws), missing=not args.table):
        done.append(data)
        if not args.table:
            print(json.dumps({"task": name, **summary(done[-1])}), flush=True)
    print(table(done))
    if args.write:
        shipped = [{**d, "tts": {k: [round(x, 4) for x in v] for k, v in d["tts"].items()}} for d in done]  # veh h
        files.write_json(NOISE_STUDY, {"tasks": {d["task"]: {**d, **summary(d)} for d in shipped}})
        head, rest = PAGE.read_text().split(TABLE_START)
        files.write_text(PAGE, head + TABLE_START + table(shipped) + TABLE_END + rest.split(TABLE_END, 1)[1])
        print(f"wrote {NOISE_STUDY} and the table of {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
