"""The regime map: where metering pays, where it cannot, and why.

Every policy runs on a scenario at several demand scales (the env's ``demand_scale``); for each
scale the map gives the paired TTS gain of each policy over no metering on the same days (mean
and 95 % CI, % of no metering's mean TTS), the queues it needed, the share of the oracle's gain,
and, as the x axis, the critical merge's 15-min peak demand / capacity on the nominal day
(:mod:`ramp_env.road.sizing`).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from agents.registry import resolve_policy
from agents.rollout import RunSpec, run_policy
from agents.statistics import BASELINE, mean_ci, paired_difference, share_of_oracle_gain
from ramp_env.task.config import EnvConfig
from ramp_env.road.sizing import critical_merge

DEFAULT_SCALES = (0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2)


def run_map(spec: RunSpec, scales: Sequence[float], policies: Sequence[str], seeds: Sequence[int],
            progress: Callable[[str], None] | None = None) -> tuple[list[dict], list[dict]]:
    """The run ``spec`` (a scenario with env options, e.g. a ``network`` file) at each demand scale:
    (records with ``demand_scale`` and ``peak_ratio``, one summary row per scale and policy:
    :func:`map_rows`)."""
    policies = list(dict.fromkeys([BASELINE, *policies]))
    scenario, records = spec.scenario, []
    for scale in scales:
        scaled = RunSpec({**spec.options, "demand_scale": float(scale)})  # a scaled task is no suite task
        net, scen = EnvConfig(**scaled.options).network_and_scenario()
        merge = critical_merge(net, scen)
        for name in policies:
            if progress:
                progress(f"{name} on {scenario} x {scale:g}")
            runs, _ = run_policy(resolve_policy(name, scenario), scaled, seeds)
            for r in runs:
                r.update(scenario=f"{scenario}@{scale:g}", demand_scale=float(scale), peak_ratio=merge.peak15_ratio,
                         merge=merge.segment)
            records += runs
    return records, map_rows(records, scenario)


def map_rows(records: Sequence[dict], scenario: str) -> list[dict]:
    """One summary row per demand scale and policy of a map's ``records`` (``run_map``'s, or its
    ``runs.json``): the paired gain over no metering (% of its mean TTS, 95 % CI), the queues, and
    the share of the oracle's gain where the oracle ran."""
    rows = []
    policies = list(dict.fromkeys(r["policy"] for r in records))
    for scale in sorted({r["demand_scale"] for r in records}):
        recs = [r for r in records if r["demand_scale"] == scale]
        key, first = recs[0]["scenario"], recs[0]
        for name in policies:
            if name == BASELINE:
                continue
            d, ci, _, ref = paired_difference(recs, key, name, BASELINE)
            queue, queue_ci = mean_ci([r["max_queue"] for r in recs if r["policy"] == name])
            row = {"scenario": scenario, "demand_scale": float(scale), "peak_ratio": first["peak_ratio"],
                   "merge": first["merge"], "policy": name, "n": sum(r["policy"] == name for r in recs),
                   "no_metering_tts": ref, "gain_pct": -100.0 * d / ref, "gain_pct_ci95": 100.0 * ci / ref,
                   "max_queue": queue, "max_queue_ci95": queue_ci,
                   "time_above_storage": float(np.mean([r["time_above_storage"] for r in recs if r["policy"] == name]))}
            if "oracle" in policies:
                row["share_of_oracle_gain"] = share_of_oracle_gain(recs, key, name, BASELINE)
            rows.append(row)
    return rows


def map_table(rows: Sequence[dict]) -> str:
    """The map as a Markdown table: one line per scale, one column per policy (gain % ± CI, max queue)."""
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    scales = sorted({(r["demand_scale"], r["peak_ratio"], r["merge"]) for r in rows})
    head = "| demand scale | peak / capacity (merge) | no-metering TTS (veh h) | " + " | ".join(policies) + " |"
    lines = [head, "|" + "---|" * (3 + len(policies)),]
    for scale, ratio, merge in scales:
        cells = {r["policy"]: r for r in rows if r["demand_scale"] == scale}
        ref = next(iter(cells.values()))["no_metering_tts"]
        parts = [f"{cells[p]['gain_pct']:+.1f} ± {cells[p]['gain_pct_ci95']:.1f} % ({cells[p]['max_queue']:.0f} veh)"
                 if p in cells else "—" for p in policies]
        lines.append(f"| {scale:g} | {ratio:.2f} ({merge}) | {ref:.0f} | " + " | ".join(parts) + " |")
    return "\n".join(lines) + "\n\nCells: paired TTS gain over no metering on the same days, mean ± 95 % CI " \
        "(% of no metering's mean TTS; positive = less time spent), and the mean of the largest ramp queue (veh).\n"
