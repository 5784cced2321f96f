"""What HERO's coordination does on one day: R1 and R2 queues, R1's green and the occupancy at R2's
merge under ALINEA (critical setpoint, the same local law HERO runs) and HERO, with HERO's
minimum-queue target of R1 and the cycles R2 is master marked.

    python scripts/plot_hero_queues.py --day 100 --out docs/figures/hero_vs_alinea_day100.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from baselines import ControllerContext, env_options, make_controller
from ramp_env.plants import PLANTS
from ramp_env.envs.vector_env import RampMeteringVectorEnv

POLICIES = {"alinea-critical": "tab:olive", "hero": "tab:red"}


def run_day(policy: str, day: int, scenario: str, model: str) -> dict[str, np.ndarray]:
    """Per-cycle series of one day (time h, queues veh, greens s, occupancies %, HERO's state)."""
    venv = RampMeteringVectorEnv(1, scenario=scenario, plant=model, **env_options(policy))
    ctrl = make_controller(policy, ControllerContext.from_env(venv))
    ctrl.reset(1)
    _, info = venv.reset(seed=[day])
    out: dict[str, list] = {}
    while True:
        _, _, term, trunc, info = venv.step(ctrl.act(info))
        out.setdefault("time_h", []).append(float(np.asarray(info["time_h"]).ravel()[0]))
        out.setdefault("queue_veh", []).append(np.asarray(info["queue_veh"])[0].copy())
        out.setdefault("green_s", []).append(np.asarray(info["green_s"])[0].copy())
        out.setdefault("occupancy_pct", []).append(np.asarray(info["occupancy_pct"])[0].copy())
        out.setdefault("master", []).append(getattr(ctrl, "master", np.zeros((1, 3), bool))[0].copy())
        out.setdefault("target_veh", []).append(getattr(ctrl, "min_queue_veh", np.zeros((1, 3)))[0].copy())
        if np.all(term | trunc):
            break
    series = {k: np.array(v) for k, v in out.items()}
    series["segment"] = ControllerContext.from_env(venv).segment
    series["critical_pct"] = ControllerContext.from_env(venv).critical_occupancy_pct
    series["storage_veh"] = ControllerContext.from_env(venv).storage_veh
    return series


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--day", type=int, default=100, help="demand-day seed (a validation day, 100-199)")
    ap.add_argument("--scenario", default="nominal")
    ap.add_argument("--plant", "--model", dest="plant", default="ctm", choices=tuple(PLANTS))
    ap.add_argument("--out", default="results/hero_vs_alinea_day100.png",
                    help="the figure (docs/figures/hero_vs_alinea_day100.png is the shipped one)")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {p: run_day(p, args.day, args.scenario, args.plant) for p in POLICIES}
    hero = runs["hero"]
    t = hero["time_h"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    panels = [(axes[0, 0], "R1 queue (veh)", lambda r: r["queue_veh"][:, 0]),
              (axes[0, 1], "R2 queue (veh)", lambda r: r["queue_veh"][:, 1]),
              (axes[1, 0], "R1 green (s per 40 s cycle)", lambda r: r["green_s"][:, 0]),
              (axes[1, 1], "occupancy at R2's merge, S4 (%)", lambda r: r["occupancy_pct"][:, hero["segment"][1]])]
    master = hero["master"][:, 1]
    for ax, label, get in panels:
        for p, colour in POLICIES.items():
            ax.plot(runs[p]["time_h"], get(runs[p]), color=colour, lw=1.3, label=p)
        ax.fill_between(t, 0, 1, where=master, transform=ax.get_xaxis_transform(), color="tab:red", alpha=0.08,
                        lw=0, label="HERO: R2 master, R1 slave")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, 0].plot(t, np.where(hero["target_veh"][:, 0] > 0, hero["target_veh"][:, 0], np.nan), "--", color="tab:red",
                    lw=1.0, label="HERO: R1 minimum-queue target")
    for ax, r in ((axes[0, 0], 0), (axes[0, 1], 1)):
        ax.axhline(hero["storage_veh"][r], color="k", lw=0.8, ls=":", label="storage")
        ax.set_ylim(0, 1.05 * hero["storage_veh"][r])
    axes[1, 1].axhline(hero["critical_pct"][1], color="k", lw=0.8, ls=":", label="critical occupancy")
    axes[1, 0].set_ylim(14, 30)
    for ax in axes[1]:
        ax.set_xlabel("time of day (h)")
    for ax in axes.ravel():
        ax.legend(fontsize=7, loc="upper left")
    plant = {"ctm": "Godunov LWR plant", "metanet": "METANET plant"}[args.plant]
    fig.suptitle(f"HERO vs ALINEA (same local law, critical setpoint): {args.scenario}, {plant}, validation day {args.day}")
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
