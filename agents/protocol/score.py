"""The normalized score of a policy on the suite, against the shipped references (:mod:`agents.protocol.references`).

Per task, on the reference's test days: score = mean(TTS_dark - TTS_P) / mean(TTS_dark - TTS_ref)
(0 = dark signals, 1 = the best known plan), with a paired bootstrap 95 % CI (days resampled
together for the policy, dark signals and the reference; :data:`agents.protocol.references.SETUP`'s
resamples and seed). A task whose reference gain is not reliably above
:data:`ramp_env.suite.DO_NO_HARM_ROOM_PCT` % of dark signals' mean TTS (the lower end of its paired
bootstrap 95 % CI below it; decided from the shipped data) is a *do-no-harm* task: it reports the
TTS change against dark signals, 100 mean(TTS_dark - TTS_P) / mean(TTS_dark) (%, positive = less
time spent) with its CI, and a violation where it is below :data:`ramp_env.suite.DO_NO_HARM_LIMIT_PCT`.
The aggregate of a policy: its mean score over the tasks with room, and its count of violations.
Only the submitted policies run; dark signals' and the reference's TTS come from the shipped files.
Agents that are not warm starts of the references ship their run records as *submissions*
(:mod:`agents.protocol.leaderboard`: checked before they are shown), scored from the files beside the
references' policies on the leaderboard.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from agents.actors import CLASSICAL, MTFC_CONTROLLERS
from agents.evaluation import run_task
from agents.protocol.references import DARK, REFERENCE, REFERENCES_DIR, SETUP, load, task_policy
from agents.registry import agent_kinds
from ramp_env.suite import DO_NO_HARM_LIMIT_PCT, DO_NO_HARM_ROOM_PCT, get_task
from ramp_env.envs.vector_env import RampMeteringVectorEnv

def by_policy(records: Sequence[dict], policy: str, days: Sequence[int]) -> np.ndarray:
    """TTS (veh h) of ``policy`` on ``days``, in order; ValueError naming the missing days."""
    tts = {r["seed"]: r["tts"] for r in records if r["policy"] == policy}
    missing = [d for d in days if d not in tts]
    if missing:
        raise ValueError(f"no records of {policy!r} on days {missing}")
    return np.array([tts[d] for d in days], dtype=float)


def room_pct(dark: np.ndarray, ref: np.ndarray) -> float:
    """The reference's mean gain over dark signals, % of dark signals' mean TTS."""
    return float(100.0 * (dark - ref).mean() / dark.mean())


def bootstrap_ci(statistic: Callable[[np.ndarray], np.ndarray], n_days: int, resamples: int = SETUP.bootstrap_resamples,
                 seed: int = SETUP.bootstrap_seed) -> tuple[float, float]:
    """The 2.5 and 97.5 percentiles of ``statistic(idx)`` over ``resamples`` resamples of the days
    (``idx`` (resamples, days) row indices, drawn with replacement from a seeded generator)."""
    idx = np.random.default_rng(seed).integers(0, n_days, (resamples, n_days))
    with np.errstate(divide="ignore", invalid="ignore"):  # a resample of days without room: dropped below
        values = statistic(idx)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.percentile(values, [2.5, 97.5])
    return float(lo), float(hi)


def task_score(task_name: str, policy: str, tts: np.ndarray, dark: np.ndarray, ref: np.ndarray,
               do_no_harm: bool | None = None) -> dict:
    """One policy's score on one task from per-day TTS (veh h) of it, dark signals and the reference.
    ``do_no_harm``: whether the task is scored as a TTS change (None: where the reference's room
    is not reliably above :data:`ramp_env.suite.DO_NO_HARM_ROOM_PCT`, the rule of score version 1)."""
    room = room_pct(dark, ref)
    room_ci = bootstrap_ci(lambda i: 100.0 * (dark[i] - ref[i]).mean(1) / dark[i].mean(1), tts.size)
    # a share of the gain only where the room is reliably there: its CI wholly above the threshold
    row = {"task": task_name, "policy": policy, "n_days": int(tts.size), "dark_tts": float(dark.mean()),
           "reference_tts": float(ref.mean()), "reference_gain_pct": room, "reference_gain_pct_ci95": room_ci,
           "do_no_harm": room_ci[0] < DO_NO_HARM_ROOM_PCT if do_no_harm is None else bool(do_no_harm)}
    delta = 100.0 * (dark - tts).mean() / dark.mean()
    row["delta_tts_pct"] = float(delta)
    row["delta_tts_pct_ci95"] = bootstrap_ci(lambda i: 100.0 * (dark[i] - tts[i]).mean(1) / dark[i].mean(1), tts.size)
    row["violation"] = bool(delta < DO_NO_HARM_LIMIT_PCT)
    gain_ref = (dark - ref).mean()
    if row["do_no_harm"]:
        row["score"], row["score_ci95"] = None, None
    else:
        row["score"] = float((dark - tts).mean() / gain_ref)
        row["score_ci95"] = bootstrap_ci(lambda i: (dark[i] - tts[i]).mean(1) / (dark[i] - ref[i]).mean(1), tts.size)
    return row


def aggregate(rows: Sequence[dict]) -> list[dict]:
    """Per policy: the mean score over the tasks with room, their count, and the do-no-harm violations."""
    out = []
    for policy in dict.fromkeys(r["policy"] for r in rows):
        mine = [r for r in rows if r["policy"] == policy]
        room = [r["score"] for r in mine if not r["do_no_harm"]]
        out.append({"policy": policy, "mean_score": float(np.mean(room)) if room else float("nan"), "tasks_with_room": len(room),
                    "do_no_harm_tasks": sum(r["do_no_harm"] for r in mine),
                    "violations": sum(r["do_no_harm"] and r["violation"] for r in mine)})
    return out


def score_records(records: Sequence[dict], data: dict, policies: Sequence[str]) -> list[dict]:
    """Score rows of ``policies`` from ``records`` (as ``evaluate`` writes them) on a task's shipped
    reference ``data``'s days."""
    days = data["days"]
    dark, ref = by_policy(data["records"], DARK, days), by_policy(data["records"], REFERENCE, days)
    return [task_score(data["task"], p, by_policy(records, p, days), dark, ref) for p in policies]


def resolve_on(name: str, task) -> tuple[object | None, str | None]:
    """``name`` as a policy on ``task``, or None and why it does not run there (a registered agent
    that says so, :attr:`agents.registry.AgentKind.unavailable`, or fails to build there, e.g. no
    model ships for the task; a speed-limit controller on a task without speed limits); unknown
    names raise ValueError."""
    kind = agent_kinds().get(name)
    if kind is not None:
        why = kind.unavailable(task.scenario, task.name)
        if why is not None:
            return None, why
        try:
            return task_policy(name, task), None
        except ValueError as err:
            return None, str(err)
    policy = task_policy(name, task)
    if policy.env_options.get("vsl") and not task.options.get("vsl"):
        return None, f"{name} sets speed limits (env option vsl); task {task.name!r} has none"
    return policy, None


def resolve_all(policies: Sequence[str], tasks: Sequence[str]) -> tuple[dict[tuple[str, str], tuple], list[str]]:
    """:func:`resolve_on` for every (task, policy) pair, and why the skipped ones do not run; every
    model checked against every task's spaces before anything runs (ValueError naming the pair)."""
    resolved = {(t, p): resolve_on(p, get_task(t)) for t in tasks for p in policies}
    for (t, p), (policy, _) in resolved.items():
        if policy is not None and policy.check is not None:
            why = policy.check(RampMeteringVectorEnv(1, **get_task(t).env_options(**policy.env_options)))
            if why is not None:
                raise ValueError(f"policy {p!r} on task {t!r}: {why}")
    return resolved, [why for policy, why in resolved.values() if policy is None]


def run_scores(policies: Sequence[str], tasks: Sequence[str], progress: Callable[[str], None] | None = None,
               references: Path = REFERENCES_DIR) -> tuple[list[dict], list[dict], list[str]]:
    """Run ``policies`` (names, model folders, ``MODULE:FACTORY``) on every task's reference days
    (the references in ``references``: the shipped ones by default); returns (score rows, records,
    the skipped pairs and why: :func:`resolve_on`). Unknown tasks or policies, tasks without
    references there, or a model that does not fit a task raise ValueError before anything runs."""
    shipped = {name: load(name, references)[0] for name in tasks}
    resolved, skipped = resolve_all(policies, tasks)
    rows, records = [], []
    for name, data in shipped.items():
        task = get_task(name)
        mine = [p for p in policies if resolved[(name, p)][0] is not None]
        recs = []
        for p in mine:
            if progress:
                progress(f"{p} on {name}")
            recs += run_task(resolved[(name, p)][0], task, data["days"])[0]
        rows += score_records(recs, data, mine)
        records += recs
    return rows, records, skipped


def best_classical(records: Sequence[dict], days: Sequence[int]) -> str:
    """The causal classical controller (:data:`agents.actors.CLASSICAL`, tuned and ``+mtfc`` ones
    included) of lowest mean TTS over ``days`` among ``records``."""
    names = [p for p in dict.fromkeys(r["policy"] for r in records) if p in CLASSICAL or p in MTFC_CONTROLLERS]
    return min(names, key=lambda p: by_policy(records, p, days).mean())


def paired_change_pct(a: np.ndarray, b: np.ndarray) -> tuple[float, tuple[float, float]]:
    """100 mean(a − b) / mean(b) (%, negative: ``a`` spends less time) over paired days, with its
    paired bootstrap 95 % CI."""
    return (float(100.0 * (a - b).mean() / b.mean()),
            bootstrap_ci(lambda i: 100.0 * (a[i] - b[i]).mean(1) / b[i].mean(1), a.size))


# ------------------------------------------------------------------ output
def _ci(ci: Sequence[float] | None, fmt: str) -> str:
    return "" if ci is None or not all(math.isfinite(c) for c in ci) else f" [{ci[0]:{fmt}}, {ci[1]:{fmt}}]"


def cell(row: dict, ci: bool = True) -> str:
    """A table cell: the score [95 % CI], or on a do-no-harm task the TTS change % [CI] (✗ a violation);
    without ``ci``, the value alone."""
    if row["do_no_harm"]:
        return (f"{row['delta_tts_pct']:+.2f} %{_ci(row['delta_tts_pct_ci95'], '+.2f') if ci else ''}"
                + (" ✗" if row["violation"] else ""))
    return f"{row['score']:.2f}{_ci(row['score_ci95'], '.2f') if ci else ''}"


def ci_cell(row: dict) -> str:
    """The 95 % CI of a cell (:func:`cell`) alone."""
    key = "delta_tts_pct_ci95" if row["do_no_harm"] else "score_ci95"
    return _ci(row[key], "+.2f" if row["do_no_harm"] else ".2f").strip() or "—"


def markdown(rows: Sequence[dict], cis_apart: bool = False) -> str:
    """Policies x tasks, with the aggregate and a line on each task's room; ``cis_apart``: the
    95 % CIs in a second table of the same rows and columns (a narrower page)."""
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    by = {(r["task"], r["policy"]): r for r in rows}
    agg = aggregate(rows)
    first = {t: next(r for r in rows if r["task"] == t) for t in tasks}
    head = "| policy | " + " | ".join(f"{t}{' (do no harm)' if first[t]['do_no_harm'] else ''}" for t in tasks)
    lines = [head + " | mean score (tasks with room) | do-no-harm violations |", "|---" * (len(tasks) + 3) + "|"]
    labels = {a["policy"]: f"{a['policy']} †" if a["policy"] == REFERENCE else a["policy"] for a in agg}
    for a in agg:
        cells = [cell(by[(t, a["policy"])], ci=not cis_apart) if (t, a["policy"]) in by else "—" for t in tasks]
        lines.append(f"| {labels[a['policy']]} | " + " | ".join(cells) + f" | {a['mean_score']:.2f} | {a['violations']} |")
    if cis_apart:
        lines += ["", "Their 95 % CIs (paired bootstrap over the days):", "", head + " |", "|---" * (len(tasks) + 1) + "|"]
        lines += [f"| {labels[a['policy']]} | " + " | ".join(ci_cell(by[(t, a["policy"])]) if (t, a["policy"]) in by
                                                            else "—" for t in tasks) + " |" for a in agg]
    lines += ["", "Score: mean(TTS_dark − TTS_policy) / mean(TTS_dark − TTS_reference) on the reference's test days "
              "(0 = dark signals, 1 = the best known plan), [paired bootstrap 95 % CI]. Do-no-harm tasks (the reference gain's "
              f"95 % CI reaches below {DO_NO_HARM_ROOM_PCT:g} % of dark signals' TTS): TTS change vs dark signals, %, positive = less time "
              f"spent; ✗ below {DO_NO_HARM_LIMIT_PCT:g} %." + (" † the best known plan itself (non-causal: planned in "
                                                                "hindsight)." if REFERENCE in {r["policy"] for r in rows} else ""),
              "", "Room (the best known plan's gain over dark signals): " + "; ".join(
                  f"{t} {first[t]['reference_gain_pct']:.1f} %{_ci(first[t]['reference_gain_pct_ci95'], '.1f')} of "
                  f"{first[t]['dark_tts']:.0f} veh·h over {first[t]['n_days']} days"
                  for t in tasks) + "."]
    return "\n".join(lines) + "\n"


def training_note(policy: str, tasks: Sequence[str]) -> str:
    """Steps and wall time (this project's 2-core machine) of the shipped models behind a registered
    agent on ``tasks`` (their folders: :attr:`agents.registry.AgentKind.model_folder`; one per task,
    or one for all), naming the tasks whose shipped checkpoint is from the critic-only warm-up (its
    actor untrained: ``actor_warmup_steps``); "" for the others."""
    kind = agent_kinds().get(policy)
    folders = {kind.model_folder(t): t for t in tasks} if kind is not None and kind.model_folder is not None else {}
    metas = {t: json.loads((f / "meta.json").read_text()) for f, t in folders.items() if (f / "meta.json").is_file()}
    if not metas:
        return ""
    steps = sorted(m["timesteps"] / 1e6 for m in metas.values())
    minutes = sorted(m["wall_time_s"] / 60.0 for m in metas.values())
    untrained = [t for t, m in metas.items()
                 if m.get("selected", {}).get("timestep", math.inf) <= m.get("actor_warmup_steps", 0)]
    note = (f"; {', '.join(untrained)}: critic-only warm-up, actor untrained"
            if untrained else "")
    if len(metas) == 1:
        return f"1 model, {steps[0]:.1f} M steps, {minutes[0]:.0f} min{note}"
    span = (lambda v, fmt: f"{v[0]:{fmt}}" if f"{v[0]:{fmt}}" == f"{v[-1]:{fmt}}" else f"{v[0]:{fmt}}–{v[-1]:{fmt}}")
    return f"{len(metas)} models, {span(steps, '.1f')} M steps, {span(minutes, '.0f')} min each{note}"


def aggregate_markdown(rows: Sequence[dict]) -> str:
    """The aggregate per policy: mean score over the tasks with room (their count), the do-no-harm
    violations (of how many such tasks) and an agent's training (:func:`training_note`); the README's
    leaderboard. Rows that cover more tasks with room come first (a mean over two tasks does not
    rank against one over eight), best first within the same count."""
    agg = sorted(aggregate(rows), key=lambda a: (-a["tasks_with_room"],
                                                 -a["mean_score"] if math.isfinite(a["mean_score"]) else math.inf))
    lines = ["| policy | mean score (tasks with room) | do-no-harm violations | training (2 cores) |", "|---|---|---|---|"]
    for a in agg:
        label = f"{a['policy']} †" if a["policy"] == REFERENCE else a["policy"]
        ran = [r["task"] for r in rows if r["policy"] == a["policy"]]
        mean = f"{a['mean_score']:.2f}" if math.isfinite(a["mean_score"]) else "—"  # only do-no-harm tasks
        lines.append(f"| {label} | {mean} ({a['tasks_with_room']}) | {a['violations']} of "
                     f"{a['do_no_harm_tasks']} | {training_note(a['policy'], ran)} |")
    return "\n".join(lines) + "\n"


def plot_scores(rows: Sequence[dict], path, title: str | None = None):
    """A heatmap of policies x tasks: scores on the tasks with room (0 = dark signals, 1 = the best
    known plan), TTS change (%) on the do-no-harm tasks, each cell annotated with its 95 % CI."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    by = {(r["task"], r["policy"]): r for r in rows}
    if title is None:
        days = sorted({r["n_days"] for r in rows})
        title = f"Normalized scores against the shipped references ({'/'.join(map(str, days))} test days per task)"
    room = [t for t in tasks if not by[(t, policies[0])]["do_no_harm"]]
    dnh = [t for t in tasks if t not in room]
    widths = [max(len(room), 1), max(len(dnh), 1)] if dnh else [1]
    fig, axes = plt.subplots(1, 2 if dnh else 1, figsize=(2.0 + 1.25 * len(tasks), 0.9 + 0.38 * len(policies)),
                             gridspec_kw={"width_ratios": widths}, squeeze=False)
    panels = [(axes[0, 0], room, "score", TwoSlopeNorm(vcenter=0.0, vmin=-1.0, vmax=1.0), "score (0 dark signals, 1 reference)")]
    if dnh:
        panels.append((axes[0, 1], dnh, "delta_tts_pct", TwoSlopeNorm(vcenter=0.0, vmin=-3.0, vmax=3.0),
                       "TTS change vs dark signals (%)"))
    for ax, cols, key, norm, label in panels:
        z = np.array([[by[(t, p)][key] if (t, p) in by and by[(t, p)][key] is not None else np.nan for t in cols]
                      for p in policies], dtype=float)
        im = ax.imshow(np.clip(z, norm.vmin, norm.vmax), cmap="RdYlGn", norm=norm, aspect="auto")
        for i, p in enumerate(policies):
            for j, t in enumerate(cols):
                r = by.get((t, p))
                if r is None:
                    continue
                ci = r["score_ci95"] if key == "score" else r["delta_tts_pct_ci95"]
                text = f"{r[key]:.2f}" + (f"\n[{ci[0]:.2f}, {ci[1]:.2f}]" if ci and all(map(math.isfinite, ci)) else "")
                ax.text(j, i, text + (" ✗" if key != "score" and r["violation"] else ""), ha="center", va="center", fontsize=6.5)
        ax.set_xticks(range(len(cols)), cols, rotation=20, fontsize=8)
        ax.set_yticks(range(len(policies)), policies if ax is axes[0, 0] else [""] * len(policies), fontsize=8)
        fig.colorbar(im, ax=ax, fraction=0.05, pad=0.02).set_label(label, fontsize=8)
    axes[0, 0].set_title("tasks with room", fontsize=9)
    if dnh:
        axes[0, 1].set_title("do-no-harm tasks", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
