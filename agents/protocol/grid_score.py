"""Score version 2: on a grid of (test day, draw) cases, against the demand-knowing stochastic plan.

Per task (its grid references, :mod:`agents.protocol.stochastic_plan`, and the frozen protocol
:data:`PROTOCOL`, docs/protocol.md): every policy runs the same (day, draw) cases (common random
numbers). With TTS averaged over each day's draws (a balanced grid: the grand mean is the mean of
the day means), score = mean(TTS_dark - TTS_P) / mean(TTS_dark - TTS_plan) (0 = dark signals, 1 =
the stochastic plan, which knows the day's demand, not its luck), with a bootstrap 95 % CI over
days (a day resampled with all its draws). Beside it:

- the **hindsight bound** on the same scale: the shipped best known plans (they know the draws;
  :mod:`agents.protocol.references`) on the protocol's hindsight cases (test days x draw 0, each day's
  own stream), mean(dark - hindsight) / mean(dark - plan) over those cases;
- the **paired difference** against the task's comparison controller (the best causal classical
  controller on validation days, frozen in the protocol): mean(TTS_P - TTS_best) in veh h and %
  of dark signals' TTS, with its CI; ``significant`` where the CI excludes 0.

A task the protocol scores as do-no-harm reports the TTS change against dark signals (as version 1).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from agents.protocol import references as hindsight_refs
from agents.protocol.score import bootstrap_ci, resolve_all, task_score
from agents.protocol.stochastic_plan import GRID_DIR, STOCHASTIC_PLAN, cases, load
from agents.seeds import parse_seeds
from ramp_env.suite import get_task

DARK = "no-metering"
PROTOCOL_FILE = GRID_DIR / "protocol.json"


def protocol(path: Path = PROTOCOL_FILE) -> dict:
    """The frozen protocol (docs/protocol.md): days, draws, hindsight cases, and per task how it is
    scored and against which controller; ValueError where it does not ship."""
    if not Path(path).is_file():
        raise ValueError(f"no protocol file {path}: score version 2 needs it (docs/protocol.md)")
    return json.loads(Path(path).read_text())


def grid(records: Sequence[dict], policy: str, days: Sequence[int], draws: Sequence[int]) -> np.ndarray:
    """TTS (veh h) of ``policy`` on the cases days x draws, (days, draws); ValueError naming a missing case."""
    at = {(r["seed"], r.get("draw", 0)): r["tts"] for r in records if r["policy"] == policy}
    missing = [(d, k) for d in days for k in draws if (d, k) not in at]
    if missing:
        raise ValueError(f"no records of {policy!r} on (day, draw) cases {missing[:5]}{' ...' if len(missing) > 5 else ''}")
    return np.array([[at[(d, k)] for k in draws] for d in days], dtype=float)


def hindsight_bound(task: str, data: dict, proto: dict, directory: Path = hindsight_refs.REFERENCES_DIR
                    ) -> dict | None:
    """The shipped best known plans on the protocol's hindsight cases, on the score's scale
    (None where no best known plan ships for those days)."""
    found = hindsight_refs.load_or_none(task, directory)
    if found is None:
        return None
    old = found[0]
    days = [d for d in parse_seeds(proto["hindsight_days"]) if d in old["days"] and d in data["days"]]
    if not days:
        return None
    draw = int(proto["hindsight_draw"])
    dark = grid(data["records"], DARK, days, [draw])[:, 0]
    plan = grid(data["records"], STOCHASTIC_PLAN, days, [draw])[:, 0]
    known = {r["seed"]: r["tts"] for r in old["records"] if r["policy"] == hindsight_refs.REFERENCE}
    hind = np.array([known[d] for d in days])
    old_dark = {r["seed"]: r["tts"] for r in old["records"] if r["policy"] == DARK}
    drift = max(abs(old_dark[d] - x) / x for d, x in zip(days, dark))
    value = float((dark - hind).mean() / (dark - plan).mean())
    ci = bootstrap_ci(lambda i: (dark[i] - hind[i]).mean(1) / (dark[i] - plan[i]).mean(1), len(days))
    gain = float(100.0 * (dark - hind).mean() / dark.mean())
    gain_ci = bootstrap_ci(lambda i: 100.0 * (dark[i] - hind[i]).mean(1) / dark[i].mean(1), len(days))
    return {"hindsight_bound": value, "hindsight_bound_ci95": ci, "hindsight_gain_pct": gain, "hindsight_gain_pct_ci95": gain_ci,
            "hindsight_days": len(days), "hindsight_draw": draw, "hindsight_tts": float(hind.mean()), "dark_drift_rel": float(drift)}


def _bound(r: dict) -> str:
    """A row's hindsight bound: on the score's scale, or on a do-no-harm task (whose plan's gain may be
    near 0, so the ratio means nothing) its TTS gain over dark signals (% of dark TTS)."""
    if "hindsight_bound" not in r:
        return "—"
    if r["do_no_harm"]:
        return f"{r['hindsight_gain_pct']:+.2f} %{_ci(r['hindsight_gain_pct_ci95'], '+.2f')} gain vs dark"
    return f"{r['hindsight_bound']:.2f}{_ci(r['hindsight_bound_ci95'], '.2f')}"


def score_task(task: str, policy: str, tts: np.ndarray, data: dict, proto: dict,
               bound: dict | None = None) -> dict:
    """One policy's row on one task from its TTS (veh h) on the grid (days, draws) of ``data``."""
    days, draws = data["days"], data["draws"]
    dark = grid(data["records"], DARK, days, draws)
    plan = grid(data["records"], STOCHASTIC_PLAN, days, draws)
    rule = proto["tasks"][task]
    best_name = rule["comparison"]
    best = grid(data["records"], best_name, days, draws)
    row = task_score(task, policy, tts.mean(1), dark.mean(1), plan.mean(1), do_no_harm=rule["scored_as"] == "do-no-harm")
    diff = (tts - best).mean(1)
    ci = bootstrap_ci(lambda i: diff[i].mean(1), len(days))
    scale = 100.0 / float(dark.mean())
    row.update({"score_version": 2, "n_draws": len(draws), "cases": len(days) * len(draws),
                "reference": STOCHASTIC_PLAN, "comparison": best_name,
                "diff_vs_comparison_vehh": float(diff.mean()), "diff_vs_comparison_vehh_ci95": ci,
                "diff_vs_comparison_pct": float(diff.mean() * scale),
                "diff_vs_comparison_pct_ci95": (ci[0] * scale, ci[1] * scale),
                "significant": bool(ci[0] > 0.0 or ci[1] < 0.0), **(bound or {})})
    return row


def run_scores(policies: Sequence[str], tasks: Sequence[str], progress: Callable[[str], None] | None = None,
               directory: Path = GRID_DIR) -> tuple[list[dict], list[dict], list[str]]:
    """Run ``policies`` on every task's grid of cases; returns (rows, records, the skipped pairs and
    why). Unknown names, tasks without grid references, or a model that does not fit a task raise
    ValueError before anything runs."""
    proto = protocol(Path(directory) / "protocol.json")
    outside = [t for t in tasks if t not in proto["tasks"]]
    if outside:
        raise ValueError(f"tasks {outside} have no rule in score version 2's protocol (docs/protocol.md: "
                         f"{sorted(proto['tasks'])}); score them with --score-version 1")
    shipped = {name: load(name, directory)[0] for name in tasks}
    resolved, skipped = resolve_all(policies, tasks)
    from agents.evaluation import run_task

    rows, records = [], []
    for name, data in shipped.items():
        bound = hindsight_bound(name, data, proto)
        seeds, draws = cases(data["days"], data["draws"])
        for p in [p for p in policies if resolved[(name, p)][0] is not None]:
            if progress:
                progress(f"{p} on {name} ({len(seeds)} cases)")
            recs = run_task(resolved[(name, p)][0], get_task(name), seeds, draws=draws)[0]
            rows.append(score_task(name, p, grid(recs, recs[0]["policy"], data["days"], data["draws"]), data, proto, bound))
            records += recs
    return rows, records, skipped


def shipped_rows(tasks: Sequence[str], directory: Path = GRID_DIR,
                 extra: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> list[dict]:
    """Rows of every controller whose records ship in the grid references (no runs), each task's
    followed by those of ``extra``'s policies there ({task: {policy: TTS (veh h) on the task's grid
    (days, draws)}}: score 2's submissions, :mod:`agents.protocol.grid_leaderboard`)."""
    proto = protocol(Path(directory) / "protocol.json")
    rows = []
    for name in tasks:
        data = load(name, directory)[0]
        bound = hindsight_bound(name, data, proto)
        for p in [*data["policies"], STOCHASTIC_PLAN]:
            rows.append(score_task(name, p, grid(data["records"], p, data["days"], data["draws"]), data, proto, bound))
        for p, tts in (extra or {}).get(name, {}).items():
            rows.append(score_task(name, p, np.asarray(tts, dtype=float), data, proto, bound))
    return rows


def aggregate(rows: Sequence[dict]) -> list[dict]:
    """Per policy: the mean score over its tasks scored as shares (their count), its do-no-harm
    violations, and its mean paired difference against the comparison controllers over all its
    tasks (% of dark TTS), with a 95 % CI from the tasks' (independent: other days and draws)
    intervals, normal approximation; ``significant`` where it excludes 0. Compare rows of the same
    task counts only."""
    out = []
    for policy in dict.fromkeys(r["policy"] for r in rows):
        mine = [r for r in rows if r["policy"] == policy]
        shares = [r["score"] for r in mine if not r["do_no_harm"]]
        diff = float(np.mean([r["diff_vs_comparison_pct"] for r in mine]))
        se = math.sqrt(sum(((r["diff_vs_comparison_pct_ci95"][1] - r["diff_vs_comparison_pct_ci95"][0]) / (2 * 1.96)) ** 2
                           for r in mine)) / len(mine)
        ci = (diff - 1.96 * se, diff + 1.96 * se)
        out.append({"policy": policy, "tasks": len(mine), "mean_score": float(np.mean(shares)) if shares else None,
                    "tasks_scored_as_shares": len(shares), "violations": sum(r["do_no_harm"] and r["violation"] for r in mine),
                    "diff_vs_comparison_pct": diff, "diff_vs_comparison_pct_ci95": ci,
                    "significant": bool(ci[0] > 0.0 or ci[1] < 0.0)})
    return out


def _value(r: dict) -> str:
    """A row's score with its CI, or on a do-no-harm task its TTS change (% of dark TTS)."""
    return (f"{r['delta_tts_pct']:+.2f} %{_ci(r['delta_tts_pct_ci95'], '+.2f')} (do no harm)" if r["do_no_harm"]
            else f"{r['score']:.2f}{_ci(r['score_ci95'], '.2f')}")


def _ci(ci, fmt: str) -> str:
    return "" if ci is None or not all(math.isfinite(c) for c in ci) else f" [{ci[0]:{fmt}}, {ci[1]:{fmt}}]"


def markdown(rows: Sequence[dict]) -> str:
    """Per task: each policy's score (or TTS change) with its CI, its paired difference against the
    comparison controller (* where the CI excludes 0), and the task's hindsight bound."""
    lines = ["| task | policy | score [95 % CI] | vs comparison, % of dark TTS [95 % CI] |", "|---|---|---|---|"]
    for r in rows:
        value = _value(r)
        diff = f"{r['diff_vs_comparison_pct']:+.2f}{_ci(r['diff_vs_comparison_pct_ci95'], '+.2f')}{' *' if r['significant'] else ''}"
        lines.append(f"| {r['task']} | {r['policy']} | {value} | {diff} |")
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    first = {t: next(r for r in rows if r["task"] == t) for t in tasks}
    lines += ["", "Score 2: mean(TTS_dark − TTS_policy) / mean(TTS_dark − TTS_stochastic-plan) over the task's (day, draw) "
              "cases (0 = dark signals, 1 = the demand-knowing stochastic plan; above 1: better than a plan that knows the "
              "day's demand), bootstrap 95 % CI over days. vs comparison: mean(TTS_policy − TTS_comparison) as % of dark "
              "signals' TTS (negative = less time spent), * where its CI excludes 0.", "",
              "Per task: " + "; ".join(
                  f"{t}: {first[t]['n_days']} days x {first[t]['n_draws']} draws, comparison {first[t]['comparison']}"
                  + (f", hindsight bound {_bound(first[t])} ({first[t]['hindsight_days']} days, draw {first[t]['hindsight_draw']})"
                     if "hindsight_bound" in first[t] else "") for t in tasks) + "."]
    return "\n".join(lines) + "\n"


def task_table(rows: Sequence[dict]) -> str:
    """Per task, one line: the grid, how it is scored, the stochastic plan's gain over dark signals,
    the hindsight bound, and the comparison controller's score; the README's score-2 references."""
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    by = {(r["task"], r["policy"]): r for r in rows}
    lines = ["| task | cases (days × draws) | scored as | stochastic plan: TTS gain vs dark, % | hindsight bound (score; "
             "do no harm: gain vs dark) | best classical (validation days) |", "|---|---|---|---|---|---|"]
    for t in tasks:
        plan = by[(t, STOCHASTIC_PLAN)]
        best = by[(t, plan["comparison"])]
        lines.append("| " + " | ".join([
            t, f"{plan['n_days']} × {plan['n_draws']}", "do no harm" if plan["do_no_harm"] else "share",
            f"{plan['reference_gain_pct']:.2f}{_ci(plan['reference_gain_pct_ci95'], '.2f')}",
            _bound(plan),
            f"{plan['comparison']}: {_value(best)}"]) + " |")
    return "\n".join(lines) + "\n"


def aggregate_markdown(summary: Sequence[dict]) -> str:
    """:func:`aggregate`'s rows as a table: per policy its task count, mean score over the tasks scored
    as shares, do-no-harm violations, and mean paired difference against the comparison controllers."""
    lines = ["| policy | tasks | mean score (tasks scored as shares) | do-no-harm violations "
             "| vs best classical: mean TTS difference, % of dark TTS (+ = more time spent) [95 % CI] |", "|---|---|---|---|---|"]
    for a in sorted(summary, key=lambda a: (-a["tasks"], a["diff_vs_comparison_pct"])):
        score = f"{a['mean_score']:.2f} ({a['tasks_scored_as_shares']})" if a["tasks_scored_as_shares"] else "—"
        lo, hi = a["diff_vs_comparison_pct_ci95"]
        fmt = "+.3f" if max(abs(lo), abs(hi)) < 0.005 else "+.2f"  # a comparison controller's own near-0 difference
        lines.append(f"| {a['policy']} | {a['tasks']} | {score} | {a['violations']} | {a['diff_vs_comparison_pct']:{fmt}}"
                     f"{_ci(a['diff_vs_comparison_pct_ci95'], fmt)}{' *' if a['significant'] else ''} |")
    return "\n".join(lines) + "\n"
