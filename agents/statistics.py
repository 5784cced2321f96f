"""The statistics of run records: means with 95 % confidence intervals across days, paired
differences over the same days, the summary per (task, scenario, policy) with its gain over
:data:`BASELINE` and the share of the oracle's gain.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from agents.registry import policy_names
from ramp_env.suite import TASKS

#: Metrics summarised in tables, with their units.
METRICS = {"tts": "veh h", "ttd": "veh km", "mean_speed": "km/h", "max_queue": "veh", "time_above_storage": "h"}
#: The baseline every gain is relative to (paired over the same days).
BASELINE = "no-metering"


def t_quantile_975(df: int) -> float:
    """Two-sided 95 % Student t quantile (Cornish-Fisher expansion; exact table below df 3)."""
    if df < 1:
        return float("nan")
    if df <= 2:
        return (12.706, 4.303)[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2) + \
        (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3)


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (t distribution)."""
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return float(x.mean()) if x.size else float("nan"), float("nan")
    return float(x.mean()), float(t_quantile_975(x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))


def paired_difference(records: Sequence[dict], scenario: str, a: str, b: str, key: str = "tts",
                      task: str | None = None) -> tuple[float, float, float, float]:
    """Mean and 95 % CI of ``a - b`` over the seeds both ran on ``scenario`` (and ``task``: runs by
    task are apart from runs by scenario), and a's and b's means there."""
    ra = {r["seed"]: r[key] for r in records if _group(r) == (task, scenario) and r["policy"] == a}
    rb = {r["seed"]: r[key] for r in records if _group(r) == (task, scenario) and r["policy"] == b}
    common = sorted(set(ra) & set(rb))
    d, ci = mean_ci([ra[s] - rb[s] for s in common])
    return d, ci, float(np.mean([ra[s] for s in common])), float(np.mean([rb[s] for s in common]))


def _group(record: dict) -> tuple[str | None, str]:
    """(task or None, scenario): what a summary row is per, with the policy."""
    return record.get("task"), record["scenario"]


def summarize(records: Sequence[dict], baseline: str = BASELINE) -> list[dict]:
    """Per (task, scenario, policy): n, mean and 95 % CI of :data:`METRICS`; the paired TTS difference to
    ``baseline`` on the same seeds (absolute and % of the baseline's mean); and, where the
    ``oracle`` ran, the share of the oracle's gain, (TTS_base - TTS_policy) / (TTS_base - TTS_oracle)
    on the seeds all three ran."""
    rows = []
    tasks = list(TASKS)

    def group_order(g: tuple[str | None, str]) -> tuple:  # runs by scenario first, then by task in the suite's order
        return (g[0] is not None, tasks.index(g[0]) if g[0] in tasks else len(tasks), g[0] or "", g[1])

    keys = sorted({(_group(r), r["policy"]) for r in records}, key=lambda k: (group_order(k[0]), _order(k[1])))
    for (task, scenario), policy in keys:
        runs = sorted((r for r in records if _group(r) == (task, scenario) and r["policy"] == policy),
                      key=lambda r: r["seed"])
        row: dict[str, Any] = {"scenario": scenario, **({"task": task} if task is not None else {}), "policy": policy,
                               "n": len(runs), "causal": runs[0].get("causal", True)}
        for m in METRICS:
            row[m], row[f"{m}_ci95"] = mean_ci([r[m] for r in runs])
        has = {r["policy"] for r in records if _group(r) == (task, scenario)}
        if policy != baseline and baseline in has:
            d, ci, _, base_mean = paired_difference(records, scenario, policy, baseline, task=task)
            row.update({"tts_diff_vs_ref": d, "tts_diff_vs_ref_ci95": ci, "tts_diff_vs_ref_pct": 100.0 * d / base_mean})
            if "oracle" in has:
                row["share_of_oracle_gain"] = share_of_oracle_gain(records, scenario, policy, baseline, task=task)
        rows.append(row)
    return rows


def share_of_oracle_gain(records: Sequence[dict], scenario: str, policy: str, baseline: str,
                         task: str | None = None) -> float:
    """(TTS_base - TTS_policy) / (TTS_base - TTS_oracle), means over the seeds ``policy``,
    ``baseline`` and the oracle all ran on ``scenario`` (and ``task``); NaN where the oracle gains nothing."""
    by = {(r["policy"], r["seed"]): r["tts"] for r in records if _group(r) == (task, scenario)}
    seeds = sorted({s for (p, s) in by if p == policy} & {s for (p, s) in by if p == baseline}
                   & {s for (p, s) in by if p == "oracle"})
    base = np.mean([by[(baseline, s)] for s in seeds])
    gain_oracle = base - np.mean([by[("oracle", s)] for s in seeds])
    gain = base - np.mean([by[(policy, s)] for s in seeds])
    return float(gain / gain_oracle) if gain_oracle > 0 else float("nan")


def _order(policy: str) -> tuple[int, str]:
    """Where ``policy`` sorts in a summary: in :func:`~agents.registry.policy_names` order, then by name."""
    names = list(policy_names())
    return (names.index(policy), "") if policy in names else (len(names), policy)
