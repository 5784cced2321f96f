"""Each task's agent for score 2, chosen on validation days, as the frozen protocol chose its classical
comparison (issue 36's bar is then a fair pick, not the best of several agents on the test days).

Per task of score 2's protocol: every agent with a shipped score-2 submission there
(``agents/protocol/data/submissions_v2/``), the task's comparison controller (the protocol's best
classical, chosen on validation days) and dark signals run on validation cases that no agent's
checkpoint selection used (days 140-179 x draws 1-4: the PPO agents picked theirs on days 100-119,
``ppo-shared`` on 100-104, the CMA-ES searches on 100-139; the searches' ship rule read these cases
once, to check each was not behind its base). Each agent's paired difference against the comparison,
% of dark signals' TTS (each day's draws averaged, days-resampled bootstrap 95 % CI, as the score's),
and the agent with the lowest mean (a tie goes to the first name in alphabetical order): the one
``agents.doc_tables.agents_table_v2`` reports on the test grid.

    python scripts/agent_selection.py                    # every task, ~10 min on 2 cores; one JSON per task in --out
    python scripts/agent_selection.py --table            # the Markdown table of what is done, compute nothing
    python scripts/agent_selection.py --write            # ... shipped as docs/agent_selection.json

Resumes by task (``--out``); validation days only.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from agents import files
from agents.doc_tables import AGENT_SELECTION_FILE as SELECTION
from agents.evaluation import run_task
from agents.protocol.grid_leaderboard import agent_submissions
from agents.protocol.grid_score import DARK, protocol
from agents.protocol.score import bootstrap_ci
from agents.protocol.stochastic_plan import cases
from agents.seeds import VALIDATION, format_seeds, parse_seeds
from ramp_env.suite import get_task

DAYS, DRAWS = "140-179", "1-4"
ROOT = Path(__file__).resolve().parents[1]


def candidates(task: str, submissions: dict[str, dict] | None = None) -> list[str]:
    """The agents with a score-2 submission on ``task`` (``submissions``: default the shipped ones), sorted by name."""
    subs = agent_submissions() if submissions is None else submissions
    return sorted(p for p, s in subs.items() if task in s["records"])


def run(task: str, days: list[int], draws: list[int]) -> dict:
    """TTS (veh h) of every candidate, the comparison and dark signals on each (day, draw) case, day-major."""
    comparison = protocol()["tasks"][task]["comparison"]
    agents = candidates(task)
    seeds, case_draws = cases(days, draws)
    tts, wall = {}, {}
    for policy in [*agents, comparison, DARK]:
        t0 = time.perf_counter()
        tts[policy] = [round(r["tts"], 4) for r in run_task(policy, get_task(task), seeds, draws=case_draws)[0]]
        wall[policy] = round(time.perf_counter() - t0, 1)
    return {"task": task, "days": format_seeds(days), "draws": format_seeds(draws), "comparison": comparison,
            "agents": agents, "tts": tts, "wall_s": wall}


def summary(data: dict) -> dict:
    """Each agent's paired difference against the comparison (% of dark TTS, bootstrap CI over days) and the pick."""
    n_days = len(parse_seeds(data["days"]))
    per_day = {k: np.asarray(v, dtype=float).reshape(n_days, -1).mean(1) for k, v in data["tts"].items()}
    scale = 100.0 / float(per_day[DARK].mean())
    diffs, means = {}, {}
    for agent in data["agents"]:
        d = per_day[agent] - per_day[data["comparison"]]
        lo, hi = bootstrap_ci(lambda idx: d[idx].mean(1), n_days)
        means[agent] = float(d.mean() * scale)
        diffs[agent] = {"diff_pct": round(means[agent], 3), "diff_pct_ci95": [round(lo * scale, 3), round(hi * scale, 3)]}
    return {"diff_vs_comparison": diffs, "selected": min(sorted(means), key=means.get, default=None)}


def table(results: list[dict]) -> str:
    """Markdown: per task every candidate's validation difference, the pick in bold."""
    lines = ["| task | comparison | agents on the validation cases: agent − comparison, % of dark TTS [95 % CI] | chosen |",
             "|---|---|---|---|"]
    for data in results:
        s = summary(data)
        cells = []
        for agent, r in sorted(s["diff_vs_comparison"].items(), key=lambda kv: kv[1]["diff_pct"]):
            lo, hi = r["diff_pct_ci95"]
            text = f"`{agent}` {r['diff_pct']:+.2f} [{lo:+.2f}, {hi:+.2f}]"
            cells.append(f"**{text}**" if agent == s["selected"] else text)
        lines.append(f"| {data['task']} | `{data['comparison']}` | {'; '.join(cells)} | `{s['selected']}` |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    tasks = list(protocol()["tasks"])
    ap.add_argument("--tasks", default=",".join(tasks), help="comma-separated tasks of score 2's protocol (default: all)")
    ap.add_argument("--days", default=DAYS, help="validation days (default %(default)s: those no agent's checkpoint selection used)")
    ap.add_argument("--draws", default=DRAWS, help="luck draws (default %(default)s)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "agent_selection", help="one JSON per task")
    ap.add_argument("--table", action="store_true", help="print the table of the tasks done, compute nothing")
    ap.add_argument("--write", action="store_true", help=f"ship the tasks done as {SELECTION.relative_to(ROOT)}")
    args = ap.parse_args(argv)
    names = [t for t in args.tasks.split(",") if t]
    unknown = [t for t in names if t not in tasks]
    if unknown:
        raise SystemExit(f"--tasks: unknown {unknown}; score 2's tasks: {tasks}")
    days, draws = parse_seeds(args.days, "--days"), parse_seeds(args.draws, "--draws")
    if any(d not in VALIDATION for d in days):
        raise SystemExit(f"--days: validation days only ({VALIDATION.start}-{VALIDATION.stop - 1})")
    done, subs = [], agent_submissions()
    for name, data in files.resumed_by_name(names, args.out, lambda t: run(t, days, draws), missing=not args.table):
        done.append(data)
        made = (data["days"], data["draws"], data["agents"])
        if made != (format_seeds(days), format_seeds(draws), candidates(name, subs)):
            raise SystemExit(f"{args.out / name}.json: made for days {made[0]}, draws {made[1]} and agents {made[2]}, "
                             f"not this run's; remove it or choose another --out")
        if not args.table:
            print(json.dumps({"task": name, **summary(done[-1])}), flush=True)
    print(table(done))
    if args.write:
        with files.locked(SELECTION.parent):
            shipped = json.loads(SELECTION.read_text())["tasks"] if SELECTION.is_file() else {}
            shipped.update({d["task"]: {**d, **summary(d)} for d in done})  # the tasks not run here stay as shipped
            files.write_json(SELECTION, {"tasks": {t: shipped[t] for t in tasks if t in shipped}})
        print(f"wrote {SELECTION} ({', '.join(d['task'] for d in done)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
