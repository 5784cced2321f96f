"""Headless PNG figures (matplotlib, Agg) as a traffic paper prints them: titled with scenario,
policies and day, units on every axis, shared scales where quantities are compared.

* :func:`plot_comparison`: per scenario, the paired TTS gain over no metering (positive = less
  time spent, 95 % CI across days) beside absolute TTS bars from 0;
* :func:`plot_day`: the paper's figures for one day: detector flow, occupancy, speed per segment
  (policies overlaid); per ramp, small multiples with one row per policy: greens (steps) with the
  queue override shaded and queues, ramp flow against demand, and the setpoints chosen by the
  policies that have them; space-time occupancy maps in km with segment boundaries and ramps marked;
* :func:`plot_learning_curves`: validation TTS against training steps, paired with dark signals', with reference levels;
* :func:`plot_regime_map`: gains and queues against the critical merge's demand/capacity.
* :func:`write_day_figures`, :func:`learning_curve_figures`: those figures of the runs of a results
  or training folder.

Sign convention everywhere: TTS *gain* = reference minus policy, positive = less time spent.
"""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

if TYPE_CHECKING:
    from agents.rollout import RunSpec

#: Line colours per policy, fixed so that every figure uses the same.
COLOURS = {"no-metering": "black", "fixed-time": "tab:gray", "alinea-critical": "tab:olive", "alinea": "tab:blue",
           "pi-alinea": "tab:cyan", "ip": "tab:orange", "hero": "tab:purple", "alinea-tuned": "navy",
           "pi-alinea-tuned": "teal", "ip-tuned": "saddlebrown", "hero-tuned": "indigo", "mpc": "tab:brown",
           "oracle": "tab:pink", "ppo": "tab:green"}


#: How figure titles name the plant of a run (the ``model`` option).
PLANT_TITLES = {"ctm": "Godunov LWR plant", "metanet": "METANET plant"}

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colour(name: str, k: int) -> str:
    return COLOURS.get(name, "darkgreen" if "/" in name else f"C{k % 10}")


def _label(name: str) -> str:
    """A policy's name in a figure; an outside method ``.../file.py:factory`` as ``file.py:factory``,
    a trained model's folder as ``model (folder)``."""
    if ":" in name:
        return Path(name).name
    if "/" in name:
        return f"model ({Path(name).name})"
    return {"oracle": "oracle (hindsight)", "mpc": "mpc (privileged)"}.get(name, name)


def plot_comparison(summary: Sequence[dict], out: Path, reference: str = "no-metering", days: str = "",
                    plant: str = "") -> Path:
    """Per scenario (or suite task, for rows run by task): paired TTS gain over ``reference`` (% of
    its mean TTS, 95 % CI across days; positive = less time spent) beside the mean TTS (veh h, 95 %
    CI across days, axis from 0); ``days`` and ``plant`` (``ctm`` or ``metanet``) go in the title when given."""
    plt = _plt()
    scenarios = list(dict.fromkeys(r.get("task") or r["scenario"] for r in summary))  # the summary's order for tasks
    if not any("task" in r for r in summary):
        scenarios.sort(key=lambda sc: (sc != "nominal", sc))
    fig, axes = plt.subplots(len(scenarios), 2, figsize=(13, 0.45 * max(len(summary), 8) + 1.5), squeeze=False)
    tts_max = 1.05 * max(r["tts"] + (r["tts_ci95"] if math.isfinite(r["tts_ci95"]) else 0.0) for r in summary)
    for s, scen in enumerate(scenarios):
        rows = [r for r in summary if (r.get("task") or r["scenario"]) == scen]
        names = [r["policy"] for r in rows]
        y = np.arange(len(rows))[::-1]
        colours = [_colour(n, k) for k, n in enumerate(names)]
        ax = axes[s, 0]
        ref_tts = next((r["tts"] for r in rows if r["policy"] == reference), None)
        gain = [-r.get("tts_diff_vs_ref_pct", 0.0) for r in rows]
        ci = [100.0 * r["tts_diff_vs_ref_ci95"] / ref_tts if "tts_diff_vs_ref" in r and ref_tts else 0.0 for r in rows]
        ax.barh(y, gain, xerr=ci, color=colours, capsize=3, alpha=0.85)
        ax.axvline(0.0, color="black", lw=0.8)
        ax.set_yticks(y, [_label(n) for n in names], fontsize=8)
        ax.set_xlabel(f"TTS gain vs {reference} (% of its TTS, positive = less time spent;\n"
                      "bars: paired mean, error bars: 95 % CI across days)")
        ax.set_title(f"{scen}: paired gain in total time spent", fontsize=10)
        ax.grid(axis="x", alpha=0.3)
        ax = axes[s, 1]
        ax.barh(y, [r["tts"] for r in rows], xerr=[r["tts_ci95"] for r in rows], color=colours, capsize=3, alpha=0.85)
        ax.set_xlim(0.0, tts_max)  # one scale for every scenario
        ax.set_yticks(y, [_label(n) for n in names], fontsize=8)
        ax.set_xlabel("total time spent (veh h; bars: mean, error bars: 95 % CI across days)")
        ax.set_title(f"{scen}: total time spent", fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    where = f", {PLANT_TITLES[plant]}" if plant in PLANT_TITLES else ""
    fig.suptitle(f"Policies against no metering{where}{f', test days {days}' if days else ''}")
    return _save(fig, out)


def plot_day(traces: Mapping[str, dict[str, np.ndarray]], i: int, seed: int, scenario: str, network, out_dir: Path,
             prefix: str) -> list[Path]:
    """The paper's figures for run ``i`` (demand day ``seed``) of every policy's trace (arrays
    (cycles, runs, ...)), the policies overlaid; returns the written paths."""
    plt = _plt()
    out_dir.mkdir(parents=True, exist_ok=True)
    names = list(traces)
    who = f"{scenario}, day {seed}"
    seg_names = network.segment_names
    paths = []
    # per segment: flow, occupancy, speed (one column per quantity, one scale per column)
    quantities = (("flow_vehph", "flow (veh/h)"), ("occupancy_pct", "occupancy (%)"), ("speed_kmh", "speed (km/h)"))
    fig, axes = plt.subplots(len(seg_names), 3, figsize=(13, 1.7 * len(seg_names) + 1), sharex=True, sharey="col")
    for k, name in enumerate(names):
        tr = traces[name]
        t = tr["time_h"][:, i]
        for g in range(len(seg_names)):
            for col, (key, _) in enumerate(quantities):
                axes[g, col].plot(t, tr[key][:, i, g], lw=0.9, color=_colour(name, k), label=_label(name))
    for g, seg in enumerate(seg_names):
        axes[g, 0].set_ylabel(seg, rotation=0, labelpad=15, fontsize=9)
    for col, (_, label) in enumerate(quantities):
        axes[0, col].set_title(label, fontsize=10)
        axes[-1, col].set_xlabel("time of day (h)")
        for g in range(len(seg_names)):
            axes[g, col].grid(alpha=0.3)
    _legend_on_top(fig, axes[0, 0], len(names))
    fig.suptitle(f"Detector measurements per segment (entry of each segment): {who}", y=1.045)
    paths.append(_save(fig, out_dir / f"{prefix}_segments.png"))
    # per ramp, one row of small multiples per policy: greens and queues, then ramp flow against demand
    paths.append(_plot_ramp_signals(traces, i, who, network, out_dir / f"{prefix}_ramps.png"))
    paths.append(_plot_ramp_flows(traces, i, who, network, out_dir / f"{prefix}_ramp_flows.png"))
    if any("setpoint_pct" in tr for tr in traces.values()):
        paths.append(_plot_setpoints(traces, i, who, network, out_dir / f"{prefix}_setpoints.png"))
    paths.append(plot_space_time(traces, i, who, network, out_dir / f"{prefix}_spacetime.png"))
    return paths


def _policy_grid(plt, names: Sequence[str], network, height: float = 1.9):
    """A grid of small multiples, one row per policy and one column per ramp, shared axes."""
    n_r = len(network.onramps)
    fig, axes = plt.subplots(len(names), n_r, figsize=(4.3 * n_r, height * len(names) + 1.2), sharex=True, sharey=True,
                             squeeze=False)
    for r, ramp in enumerate(network.onramps):
        axes[0, r].set_title(f"{ramp.name} (merges into {ramp.segment})", fontsize=10)
        axes[-1, r].set_xlabel("time of day (h)")
    for k, name in enumerate(names):
        axes[k, 0].annotate(_label(name), xy=(0.0, 1.0), xycoords="axes fraction", xytext=(2, -2), textcoords="offset points",
                            fontsize=9, fontweight="bold", va="top", color=_colour(name, k))
        for ax in axes[k]:
            ax.grid(alpha=0.3)
    return fig, axes


def _figure_legend(fig, axes, title_y: float) -> float:
    """One legend above the grid from the distinct labels of ``axes``; returns the title's height."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=8, bbox_to_anchor=(0.5, 1.0))
    return title_y + 0.025 * math.ceil(len(labels) / 5)


def _plot_ramp_signals(traces, i: int, who: str, network, out: Path) -> Path:
    """Per policy and ramp: the applied green (s, steps), the cycles the queue override forced a
    full-cycle green marked (red ticks on top), and the queue (veh, right axis) against the ramp's storage."""
    plt = _plt()
    names = list(traces)
    fig, axes = _policy_grid(plt, names, network)
    q_max = 1.05 * max(max(r.storage_veh for r in network.onramps),
                       max(float(tr["queue_veh"][:, i].max()) for tr in traces.values()))
    twins = []
    for k, name in enumerate(names):
        tr = traces[name]
        t = tr["time_h"][:, i]
        for r, ramp in enumerate(network.onramps):
            ax = axes[k, r]
            ax.step(t, tr["green_s"][:, i, r], where="pre", lw=0.8, color=_colour(name, k), label="green (s per 40 s cycle)")
            forced = tr["override"][:, i, r].astype(bool)
            ax.plot(t[forced], np.full(forced.sum(), 43.0), ls="none", marker="|", ms=6, color="tab:red",
                    label="cycle forced to full green by the queue override")
            ax.set_ylim(0.0, 45.0)
            tw = ax.twinx()
            tw.plot(t, tr["queue_veh"][:, i, r], color="tab:purple", lw=1.0, label="queue (veh, right axis)")
            tw.axhline(ramp.storage_veh, color="tab:purple", lw=0.8, ls=":", label="storage (veh, right axis)")
            tw.set_ylim(0.0, q_max)
            if r < len(network.onramps) - 1:
                tw.set_yticklabels([])
            else:
                tw.set_ylabel("queue (veh)", fontsize=8, color="tab:purple")
            twins.append(tw)
        axes[k, 0].set_ylabel("green (s)", fontsize=8)
    y = _figure_legend(fig, [axes[0, 0], twins[0]], 1.04)
    fig.suptitle(f"Ramp greens, overrides and queues, one row per policy: {who}", y=y)
    return _save(fig, out)


def _plot_ramp_flows(traces, i: int, who: str, network, out: Path) -> Path:
    """Per policy and ramp: the ramp's flow into the motorway (veh/h) against its demand (arrivals)."""
    plt = _plt()
    names = list(traces)
    fig, axes = _policy_grid(plt, names, network, height=1.6)
    for k, name in enumerate(names):
        tr = traces[name]
        t = tr["time_h"][:, i]
        for r in range(len(network.onramps)):
            ax = axes[k, r]
            ax.step(t, tr["ramp_flow_vehph"][:, i, r], where="pre", lw=0.7, color=_colour(name, k), label="ramp flow (veh/h)")
            ax.plot(t, tr["ramp_demand_vehph"][:, i, r], color="black", lw=1.1, ls="--", zorder=3, label="demand (arrivals, veh/h)")
        axes[k, 0].set_ylabel("veh/h", fontsize=8)
    y = _figure_legend(fig, [axes[0, 0]], 1.04)
    fig.suptitle(f"Ramp flow into the motorway against demand, one row per policy: {who}", y=y)
    return _save(fig, out)


def _plot_setpoints(traces, i: int, who: str, network, out: Path) -> Path:
    """Per policy whose action or law is an occupancy setpoint, and ramp: the setpoint it chose (%)
    against the occupancy measured where the ramp merges and the diagram's critical occupancy."""
    plt = _plt()
    names = [n for n, tr in traces.items() if "setpoint_pct" in tr]
    fig, axes = _policy_grid(plt, names, network, height=1.8)
    seg = network.ramp_segment_index
    for k, name in enumerate(names):
        tr = traces[name]
        t = tr["time_h"][:, i]
        colour = _colour(name, list(traces).index(name))
        for r in range(len(network.onramps)):
            ax = axes[k, r]
            ax.plot(t, tr["occupancy_pct"][:, i, seg[r]], color="0.6", lw=0.6, label="measured occupancy (%)")
            ax.step(t, tr["setpoint_pct"][:, i, r], where="pre", lw=1.2, color=colour, label="setpoint To* chosen (%)")
            ax.axhline(network.segments[seg[r]].diagram.critical_occupancy_pct, color="black", lw=0.8, ls=":",
                       label="critical occupancy (%)")
        axes[k, 0].set_ylabel("occupancy (%)", fontsize=8)
    y = _figure_legend(fig, [axes[0, 0]], 1.04)
    fig.suptitle(f"Occupancy setpoints chosen, one row per policy with a setpoint: {who}", y=y)
    return _save(fig, out)


def plot_space_time(traces: Mapping[str, dict[str, np.ndarray]], i: int, who: str, network, out: Path) -> Path:
    """Space-time occupancy of run ``i``, one panel per policy, one colour scale: distance in km
    from the upstream end, segment boundaries (dotted) and on-ramp merges (arrows) marked."""
    plt = _plt()
    names = list(traces)
    edges = np.concatenate([[0.0], np.cumsum(network.cell_length_km_array)])
    seg_start = edges[network.first_cell]
    ncols = len(names) if len(names) <= 6 else math.ceil(len(names) / 2)
    nrows = math.ceil(len(names) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols + 1.5, 4.8 * nrows), sharex=True, sharey=True,
                             squeeze=False)
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    im = None
    for k, name in enumerate(names):
        tr, ax = traces[name], axes.flat[k]
        t = tr["time_h"][:, i]
        t_edges = np.concatenate([t - (t[1] - t[0]), t[-1:]]) if t.size > 1 else np.array([t[0] - 0.01, t[0]])
        im = ax.pcolormesh(t_edges, edges, tr["cell_occupancy_pct"][:, i, :].T, cmap="RdYlGn_r", vmin=0.0, vmax=40.0,
                           shading="flat")
        for x, seg in zip(seg_start, network.segment_names):
            ax.axhline(x, color="white", lw=0.6, ls=":")
            if k % ncols == 0:
                ax.text(t_edges[0], x + 0.05, seg, color="white", fontsize=7, va="bottom")
        for ramp in network.onramps:
            x = seg_start[network.segment_index(ramp.segment)]
            ax.annotate(ramp.name, xy=(t_edges[-1], x), xytext=(t_edges[-1] + 0.12, x), fontsize=7, va="center",
                        arrowprops={"arrowstyle": "->", "lw": 0.8}, annotation_clip=False)
        ax.set_title(_label(name), fontsize=10)
        if k + ncols >= len(names):
            ax.set_xlabel("time of day (h)")
            ax.xaxis.set_tick_params(labelbottom=True)
    for row in axes:
        row[0].set_ylabel("distance from the upstream end (km),\ntraffic upwards")
    fig.colorbar(im, ax=axes.ravel().tolist(), label="occupancy (%)", pad=0.05)
    fig.suptitle(f"Space-time occupancy: {who}")
    return _save(fig, out, tight=False)


def plot_learning_curves(curves: Mapping[str, tuple[Path, np.ndarray]], reward_scale: float, out: Path,
                         dark_tts: np.ndarray, references: Mapping[str, np.ndarray] | None = None, title: str = "") -> Path:
    """Validation TTS against training timesteps, from SB3 ``EvalCallback`` logs, paired with dark
    signals' on the same validation days: the mean of TTS − TTS_dark (veh h per day, = -return /
    reward_scale − TTS_dark) with its 95 % CI across days, one line per label. ``curves``: label ->
    (log, the validation day of each logged episode as an index into ``dark_tts``, veh h per day;
    a per-ramp run logs one episode per agent); ``references``: name -> its TTS on the same days,
    drawn as levels."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    n = dark_tts.size
    for k, (label, (path, day_of)) in enumerate(curves.items()):
        d = np.load(path)
        tts = -d["results"] / reward_scale  # (evaluations, episodes)
        per_day = np.stack([np.bincount(day_of, row, minlength=n) / np.bincount(day_of, minlength=n) for row in tts])
        diff = per_day - dark_tts
        ci = 1.96 * diff.std(axis=1, ddof=1) / np.sqrt(n)
        ax.errorbar(d["timesteps"] / 1e6, diff.mean(axis=1), yerr=ci, capsize=2, color=f"C{k + 2}",
                    label=f"{label} (best {diff.mean(axis=1).min():+.0f})")
    for k, (name, level) in enumerate((references or {}).items()):
        mean = float((level - dark_tts).mean())
        ax.axhline(mean, color=_colour(name, k), ls=("--", ":", "-.")[k % 3], lw=1.3,  # two tuned controllers share a hue
                   label=f"{_label(name)}: {mean:+.0f}")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel("training steps (millions of 40 s cycles; per-ramp runs: of ramp-cycles)")
    ax.set_ylabel(f"TTS − dark signals' TTS (veh h per day;\nmean over {n} validation days, bars 95 % CI)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.19))  # below the axes: never on a curve
    ax.set_title(textwrap.fill(title or "PPO learning curves on validation days", 75))
    return _save(fig, out)


def plot_regime_map(rows: Sequence[dict], out: Path, title: str) -> Path:
    """Paired TTS gain over no metering (%, mean and 95 % CI) and the largest ramp queue (veh)
    against the critical merge's 15-min peak demand / capacity, one line per policy."""
    plt = _plt()
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    fig, (ax_gain, ax_queue) = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    for k, name in enumerate(policies):
        rs = sorted((r for r in rows if r["policy"] == name), key=lambda r: r["peak_ratio"])
        x = np.array([r["peak_ratio"] for r in rs]) + (k - (len(policies) - 1) / 2) * 0.002  # dodge the bars
        style = {"ls": "--"} if name in ("oracle", "mpc") else {}
        kw = {"capsize": 3, "marker": "o", "ms": 4, "label": _label(name), "color": _colour(name, k), **style}
        ax_gain.errorbar(x, [r["gain_pct"] for r in rs], yerr=[r["gain_pct_ci95"] for r in rs], **kw)
        ax_queue.errorbar(x, [r["max_queue"] for r in rs], yerr=[r["max_queue_ci95"] for r in rs], **kw)
    ax_gain.axhline(0.0, color="black", lw=0.8)
    ax_gain.set_ylabel("TTS gain over no metering (%, positive = less time spent)")
    ax_gain.set_title("paired gain: mean, error bars 95 % CI across days", fontsize=10)
    ax_queue.set_ylabel("largest ramp queue of the day (veh)")
    ax_queue.set_title("queues needed: mean, error bars 95 % CI across days", fontsize=10)
    ax_queue.set_ylim(bottom=0.0)
    merge = rows[0]["merge"] if rows else ""
    for ax in (ax_gain, ax_queue):
        ax.set_xlabel(f"15-min peak demand / capacity at the {merge} merge (nominal day)")
        ax.grid(alpha=0.3)
    ax_gain.legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, out)


def _legend_on_top(fig, ax, n: int) -> None:
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(n, 6), fontsize=8, bbox_to_anchor=(0.5, 0.985))


def _save(fig, path: Path, tight: bool = True) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=90, bbox_inches="tight")
    _plt().close(fig)
    return path


# ------------------------------------------------------------------ the figures of runs
def write_day_figures(traces: Mapping[tuple[str, str], dict[str, np.ndarray]], seeds: Sequence[int], day: int,
                      specs: Mapping[str, RunSpec], out: Path) -> list[Path]:
    """The per-day figures (:func:`plot_day`) into ``out/figures`` of every run label of ``traces``
    (keyed by (label, policy); a label is a scenario or a task; ``specs``: each label's run), its
    policies overlaid; ValueError if ``day`` is not run."""
    from ramp_env.task.config import EnvConfig

    if day not in seeds:
        raise ValueError(f"--day {day} is not among the seeds run ({seeds[0]}..{seeds[-1]})")
    paths = []
    for label in dict.fromkeys(s for s, _ in traces):
        net, scenario = EnvConfig(**specs[label].options).network_and_scenario()
        name = label if specs[label].task is not None else scenario.name
        chosen = {Path(p).name: tr for (s, p), tr in traces.items() if s == label}
        paths += plot_day(chosen, seeds.index(day), day, name, net, out / "figures", f"{name}_day{day}")
    return paths


def learning_curve_figures(res: Path, out: Path, references: Sequence[str]) -> list[Path]:
    """One figure (:func:`plot_learning_curves`) per suite task (or scenario and plant, for a run on
    no task; or set of tasks, for a shared per-ramp run) of the training runs under ``res``:
    validation TTS paired with dark signals' on the same days, with the ``references`` on those
    days as levels."""
    from agents.evaluation import evaluate, run_task
    from agents.rollout import RunSpec
    from agents.statistics import BASELINE
    from ramp_env.suite import get_task, task_of
    from ramp_env.task.config import EnvConfig

    runs: dict[tuple, dict[str, tuple[Path, dict]]] = {}
    for npz in sorted(res.glob("**/eval/evaluations.npz")):
        meta_path = npz.parent.parent / "meta.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        options = meta.get("env_options", {})
        days = tuple(meta.get("validation_seeds", []))
        if "tasks" in meta:  # a per-ramp run: its validation days on each of its tasks
            key = ("tasks", tuple(meta["tasks"]), days)
        else:
            task = task_of(EnvConfig(**{**options, "scenario": meta.get("scenario", "nominal")}))
            key = ("tasks", (task.name,), days) if task is not None else \
                ("scenario", str(meta.get("scenario", "nominal")), str(options.get("plant", "ctm")), days)
        kind = {"recurrent-ppo": "RecurrentPPO", "sac": "SAC", "td3": "TD3"}.get(meta.get("algo", "ppo"), "PPO") + (
            ", per-ramp" if "tasks" in meta else "") + (f", residual on {meta['residual']['base']}" if "residual" in meta else "")
        runs.setdefault(key, {})[f"{kind}: {npz.parent.parent.name}"] = (npz, meta)
    paths = []
    for key, logs in runs.items():
        days = list(key[-1])
        policies = [BASELINE, *(p for p in references if p != BASELINE)]
        if key[0] == "scenario":
            records = evaluate(policies, [RunSpec.of_scenario(key[1], plant=key[2])], days)
            cells = [(key[1], d) for d in days]
        else:
            records = [r for t in key[1] for p in policies for r in run_task(p, t, days)[0]]
            cells = [(t, d) for t in key[1] for d in days]
        index = {c: i for i, c in enumerate(cells)}
        tts = {p: np.zeros(len(cells)) for p in policies}
        for r in records:
            tts[r["policy"]][index[(r.get("task", r["scenario"]), r["seed"])]] = r["tts"]
        curves = {}
        for label, (npz, meta) in logs.items():
            if "tasks" in meta:  # one episode per agent, task by task, day by day (agents.shared_policy.task_envs)
                n_ramps = {t: len(EnvConfig(**get_task(t).env_options()).network_and_scenario()[0].ramp_names)
                           for t in key[1]}
                day_of = np.array([index[(t, d)] for t in key[1] for d in days for _ in range(n_ramps[t])])
            else:
                day_of = np.arange(len(cells))
            curves[label] = (npz, day_of)
        levels = {p: v for p, v in tts.items() if p != BASELINE and p in references}
        if key[0] == "scenario":
            stem = Path(key[1]).stem
            name = f"learning_curves_{stem}.png" if key[2] == "ctm" else f"learning_curves_{stem}_{key[2]}.png"
            where = f"PPO on {stem}, {PLANT_TITLES.get(key[2], key[2])}"
        elif len(key[1]) == 1:
            name, where = f"learning_curves_{key[1][0]}.png", f"PPO on the {key[1][0]} task"
        else:
            name, where = "learning_curves_shared.png", f"Shared per-ramp PPO on {', '.join(key[1])}"
        title = f"{where}: validation days {days[0]}-{days[-1]}" if days else where
        paths.append(plot_learning_curves(curves, EnvConfig().reward_scale, out / name, tts[BASELINE], levels, title))
    return paths
