"""The harness's outputs: the summary as a Markdown table, the run files (``runs.json``,
``runs.csv``, ``summary.md``) and the per-cycle traces in one ``.npz``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from agents import files
from agents.statistics import BASELINE

#: How the tables mark the model-based planners.
MARKS = {"mpc": "‡", "oracle": "†"}
FOOTNOTES = {"‡": ("‡ mpc: causal, privileged (reads the simulator state; forecasts demand from detector flows and ramp "
                   "arrivals; knows an incident only once it has started)."),
             "†": "† oracle: non-causal hindsight plan, the best found, not an optimum (knows the day's demand and breakdown flows in advance)."}


def _pm(mean: float, ci: float, fmt: str = ".0f") -> str:
    """``mean ± ci``, or the mean alone where the CI is undefined (a single day)."""
    return f"{mean:{fmt}} ± {ci:{fmt.lstrip('+')}}" if math.isfinite(ci) else f"{mean:{fmt}}"


def markdown_table(summary: Sequence[dict], baseline: str = BASELINE) -> str:
    """The summary as a Markdown table (mean +/- 95 % CI across days; the paired TTS *gain* over
    ``baseline``, baseline minus policy, positive = less time spent; the share of the oracle's
    gain where the oracle ran), with footnotes for the planners. The records keep the
    difference (``tts_diff_vs_ref``, policy minus baseline); only the table flips its sign."""
    share = any("share_of_oracle_gain" in r for r in summary)
    by_task = any("task" in r for r in summary)
    head = (("| task " if by_task else "") + "| scenario | policy | n | TTS (veh h) | TTD (veh km) | mean speed (km/h) | "
            f"max queue (veh) | time above storage (h) | TTS gain vs {baseline} (veh h) | TTS gain % |"
            + (" share of oracle's gain |" if share else ""))
    lines = [head, "|" + "---|" * (10 + share + by_task)]
    marks = set()
    for r in summary:
        diff = _pm(-r["tts_diff_vs_ref"], r["tts_diff_vs_ref_ci95"], "+.0f") if "tts_diff_vs_ref" in r else "—"
        pct = f"{-r['tts_diff_vs_ref_pct']:+.1f}" if "tts_diff_vs_ref" in r else "—"
        mark = MARKS.get(r["policy"], "")
        marks.add(mark)
        line = (f"| {r.get('task') or '—'} " if by_task else "") + (
            f"| {r['scenario']} | {r['policy']}{' ' + mark if mark else ''} | {r['n']} | {_pm(r['tts'], r['tts_ci95'])} | "
            f"{_pm(r['ttd'], r['ttd_ci95'])} | {_pm(r['mean_speed'], r['mean_speed_ci95'], '.1f')} | "
            f"{_pm(r['max_queue'], r['max_queue_ci95'])} | {r['time_above_storage']:.2f} | {diff} | {pct} |")
        if share:
            line += f" {r['share_of_oracle_gain']:.2f} |" if "share_of_oracle_gain" in r else " — |"
        lines.append(line)
    notes = [FOOTNOTES[m] for m in sorted(marks) if m]
    notes.append(f"TTS gain: paired over the same days, {baseline} minus policy, positive = less time spent; ± 95 % CI across days.")
    return "\n".join(lines) + "\n\n" + "\n".join(notes) + "\n"


def write_results(records: Sequence[dict], summary: Sequence[dict], out_dir: Path, markdown: str | None = None) -> dict[str, Path]:
    """Write ``runs.json`` (records and summary), ``runs.csv`` and ``summary.md`` (``markdown``, by
    default :func:`markdown_table` of the summary) into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "runs.json", "csv": out_dir / "runs.csv", "markdown": out_dir / "summary.md"}
    files.write_text(paths["json"], json.dumps({"records": list(records), "summary": list(summary)}, indent=1))
    table = io.StringIO(newline="")
    w = csv.DictWriter(table, fieldnames=list(dict.fromkeys(k for r in records for k in r)))
    w.writeheader()
    w.writerows(records)
    files.write_text(paths["csv"], table.getvalue())
    files.write_text(paths["markdown"], markdown_table(summary) if markdown is None else markdown)
    return paths


def save_traces(traces: dict[tuple[str, str], dict[str, np.ndarray]], path: Path) -> None:
    """Write the traces of :func:`agents.evaluation.run_all` (keyed by (run label, policy)) into one ``.npz`` file."""
    np.savez_compressed(path, **{f"{s}|{p}|{k}": v for (s, p), tr in traces.items() for k, v in tr.items()})


def load_traces(path: Path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """The traces :func:`save_traces` wrote into ``path``."""
    traces: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    with np.load(path) as npz:
        for key in npz.files:
            label, policy, series = key.split("|")
            traces.setdefault((label, policy), {})[series] = npz[key]
    return traces
