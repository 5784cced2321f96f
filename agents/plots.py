"""Headless PNG figures (matplotlib, Agg): the paper's per-run figures, comparisons, learning curves."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(trace: dict[str, np.ndarray], i: int, segment_names: Sequence[str], ramp_names: Sequence[str],
             storage_m: Sequence[float], out_dir: Path, prefix: str) -> list[Path]:
    """The paper's figures for run ``i`` of a trace (arrays (cycles, runs, ...)): per segment flow,
    occupancy and speed; setpoints; greens; queue lengths (m); ramp demand against flow; and a
    space-time occupancy heatmap. Returns the written paths."""
    plt = _plt()
    out_dir.mkdir(parents=True, exist_ok=True)
    t = trace["time_h"][:, i]
    paths = []

    fig, axes = plt.subplots(len(segment_names), 3, figsize=(12, 2.0 * len(segment_names)), sharex=True)
    for g, name in enumerate(segment_names):
        for col, (key, label) in enumerate((("flow_vehph", "flow (veh/h)"), ("occupancy_pct", "occupancy (%)"),
                                            ("speed_kmh", "speed (km/h)"))):
            ax = axes[g, col]
            ax.plot(t, trace[key][:, i, g], lw=1)
            ax.set_ylabel(f"{name} {label}", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time of day (h)")
    fig.suptitle(f"{prefix}: detector measurements per segment")
    paths.append(_save(fig, out_dir / f"{prefix}_segments.png"))

    panels = [("green_s", "green (s per 40 s cycle)"), ("queue_m", "queue length (m)")]
    if "setpoint_pct" in trace:
        panels.insert(0, ("setpoint_pct", "setpoint To* (%)"))
    for key, label in panels:
        fig, axes = plt.subplots(1, len(ramp_names), figsize=(4 * len(ramp_names), 3), sharey=True)
        for r, name in enumerate(ramp_names):
            axes[r].plot(t, trace[key][:, i, r], lw=1)
            if key == "queue_m":
                axes[r].axhline(storage_m[r], color="red", lw=0.8, ls=":", label="storage")
                axes[r].legend(fontsize=7)
            axes[r].set_title(name)
            axes[r].set_xlabel("time of day (h)")
        axes[0].set_ylabel(label)
        paths.append(_save(fig, out_dir / f"{prefix}_{key.split('_')[0]}.png"))

    fig, axes = plt.subplots(1, len(ramp_names), figsize=(4 * len(ramp_names), 3), sharey=True)
    for r, name in enumerate(ramp_names):
        axes[r].plot(t, trace["ramp_demand_vehph"][:, i, r], "--", lw=1, label="demand")
        axes[r].plot(t, trace["ramp_flow_vehph"][:, i, r], lw=1, label="flow")
        axes[r].set_title(name)
        axes[r].set_xlabel("time of day (h)")
    axes[0].set_ylabel("veh/h")
    axes[0].legend(fontsize=7)
    paths.append(_save(fig, out_dir / f"{prefix}_ramp_flows.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    im = ax.imshow(trace["cell_occupancy_pct"][:, i, :].T, aspect="auto", origin="lower", cmap="RdYlGn_r",
                   extent=(t[0], t[-1], 0, trace["cell_occupancy_pct"].shape[2]), vmin=0, vmax=40)
    ax.set_xlabel("time of day (h)")
    ax.set_ylabel("cell (upstream -> downstream)")
    fig.colorbar(im, label="occupancy (%)")
    ax.set_title(f"{prefix}: space-time occupancy")
    paths.append(_save(fig, out_dir / f"{prefix}_spacetime.png"))
    return paths


def plot_comparison(summary: Sequence[dict], out: Path) -> Path:
    """TTS, TTD and mean speed per policy and scenario, with 95 % confidence intervals."""
    plt = _plt()
    scenarios = list(dict.fromkeys(r["scenario"] for r in summary))
    metrics = (("tts", "TTS (veh h)"), ("ttd", "TTD (veh km)"), ("mean_speed", "mean speed (km/h)"))
    fig, axes = plt.subplots(len(scenarios), 3, figsize=(14, 3.5 * len(scenarios)), squeeze=False)
    for s, scen in enumerate(scenarios):
        rows = [r for r in summary if r["scenario"] == scen]
        names = [r["policy"] for r in rows]
        for m, (key, label) in enumerate(metrics):
            ax = axes[s, m]
            ax.bar(range(len(rows)), [r[key] for r in rows], yerr=[r[f"{key}_ci95"] for r in rows], capsize=3)
            ax.set_xticks(range(len(rows)), names, rotation=30, ha="right", fontsize=8)
            ax.set_title(f"{scen}: {label}", fontsize=9)
            lo = min(r[key] - r[f"{key}_ci95"] for r in rows)
            ax.set_ylim(bottom=max(0.0, lo * 0.9))
    return _save(fig, out)


def plot_learning_curves(curves: dict[str, Path], reward_scale: float, out: Path) -> Path:
    """Validation TTS (veh h, = -return / reward_scale) against training timesteps, from SB3
    ``EvalCallback`` logs (``evaluations.npz``), one line per label."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, path in curves.items():
        d = np.load(path)
        tts = -d["results"] / reward_scale
        ax.errorbar(d["timesteps"], tts.mean(axis=1), yerr=tts.std(axis=1), capsize=2, label=label)
    ax.set_xlabel("training timesteps")
    ax.set_ylabel("validation TTS (veh h)")
    ax.legend()
    return _save(fig, out)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _plt().close(fig)
    return path
