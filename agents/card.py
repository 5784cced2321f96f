"""The plant card: what a plant does at its bottlenecks on no-metering days, beside field targets.

``ramp-env card --plant ctm|metanet [--network ...] [--scenario nominal] [--seeds 100-119]``
runs the plant (:class:`ramp_env.plants.simulator.Simulator`, no metering, the days ``env.reset(seed=s)``
gives) and measures, from what the simulator reports each cycle (cell densities and cycle-mean
occupancies, ramp flows, the origin queue, the TTS columns):

* each cell's cycle-mean inflow and outflow (veh/h), by conservation of vehicles per cell over the
  cycle (inflow of cell 0: the origin demand less the origin queue's growth; outflow = inflow - the
  cell's vehicles gained / cycle; the next cell's inflow = outflow x (1 - off-ramp split) + the
  on-ramp's flow), and its speed = flow / density (km/h);
* a cell is *congested* when its cycle-mean density exceeds 1.2 x the plant's critical density
  (clear of the free branch near capacity); a bottleneck (a merge or a lane drop with a cell
  upstream) is the *active queue head* in a cycle when it or the cell upstream of it is congested and
  the queue ends there (or one cell, 0.5 km, downstream, the bottleneck congested too), for at least
  5 min in a row (Cassidy & Bertini 1999's active bottleneck: queue upstream, free flow downstream;
  a jam passing through is not one);
* its discharge = the bottleneck cell's outflow / its capacity while it is the active head; the speed
  and density of the congested cells upstream of it meanwhile; the backward wave speed = minus the
  slope of flow against density over the cycles a cell is inside that queue (congested with both
  neighbours congested, so that no queue tail lies in the cell), the median over its cells: the
  kinematic wave speed of the queue's states (km/h); the share of the cycles with congestion between it and the bottleneck upstream
  in which the queue is held at it (its head at the bottleneck, not a jam moving upstream);
* breakdown: the first cycle a bottleneck becomes the active head is its breakdown, observed at its
  5-min (8-cycle) inflow before it; a day without one is censored at its largest 5-min inflow
  (Brilon, Geistefeldt & Regler 2005's product-limit view); the card reports the lowest, median and
  interquartile range of the observed pre-breakdown flows (fractions of capacity) and the
  product-limit estimate of P(breakdown) at 0.90, 0.95 and 1.00 x capacity against the Weibull of
  shape 12 (median 0.97);
* speed at capacity / free-flow speed of each segment's equilibrium curve (the plant's own: the
  data-derived diagram for ctm, V(ρ) for metanet) and the origin queue's share of TTS.

Targets and sources are in :data:`TARGETS`. Vehicles counted in veh, flows veh/h, densities
veh/km/lane, speeds km/h, time min.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ramp_env.plants.simulator import Simulator
from ramp_env.task.config import EnvConfig
from ramp_env.units import SECONDS_PER_HOUR, VEHICLE_LENGTH_KM

#: Congested: cycle-mean density above this multiple of the critical density.
CONGESTED_FACTOR = 1.2
#: The breakdown window (cycles): Brilon's 5-min intervals in whole 40 s cycles.
WINDOW_CYCLES = 8
WEIBULL_SHAPE = 12.0


@dataclass(frozen=True)
class Target:
    """A field target: the allowed range [low, high] (None: open) and its source."""

    low: float | None
    high: float | None
    text: str
    source: str

    def met(self, value: float) -> bool | None:
        if self.low is None and self.high is None:
            return None
        if not math.isfinite(value):
            return False
        return (self.low is None or value >= self.low) and (self.high is None or value <= self.high)


TARGETS = {
    "discharge": Target(0.80, 0.98, "0.80-0.98 (drop 2-20 %)",
                        "HCM: drop 2-20 %, default 7 %; Cassidy & Bertini 1999 ~10 %"),
    "head_held": Target(0.90, None, ">= 0.90", "Cassidy & Bertini 1999, Bertini & Cassidy 2002: a merge's active "
                        "bottleneck stays at the merge"),
    "wave": Target(15.0, 20.0, "15-20 km/h", "~15-20 km/h (Cassidy & Bertini 1999; Treiber & Kesting 2013, "
                   "stop-and-go waves ~15 km/h)"),
    "queue_speed": Target(None, None, "below speed at capacity", "congested states"),
    "breakdown_min": Target(0.80, None, ">= 0.80", "no breakdown far below capacity (breakdown flows Weibull, "
                            "Brilon et al. 2005)"),
    "breakdown_median": Target(0.90, 1.05, "0.90-1.05", "Brilon et al. 2005: Weibull, shape 9-15, median ~0.97 C"),
    "breakdown_iqr": Target(0.02, None, ">= 0.02 (random)", "Brilon et al. 2005: breakdown flows random "
                            "(draws' IQR 0.13 C at shape 12)"),
    "speed_at_capacity": Target(0.71, 0.91, "0.71-0.91", "HCM 7th ed., basic freeway segments (c / 45 pc/mi/ln)"),
    "origin_share": Target(None, None, "—", "no field figure: a large share flags a jam reaching the entrance"),
}


def plant_curves(sim: Simulator) -> dict[str, np.ndarray]:
    """Per segment: critical density (veh/km/lane), capacity (veh/h/lane), free-flow speed and speed
    at capacity (km/h) of the plant's own equilibrium curve."""
    return sim.plant.equilibrium_curves()


def run_days(sim: Simulator, seeds: Sequence[int]) -> dict[str, np.ndarray]:
    """Run ``sim`` (no metering) over the days of ``seeds``; per cycle and cell (arrays (cycles, days,
    cells)): inflow and outflow (veh/h, by conservation), density (veh/km/lane, cycle mean), lanes;
    and the TTS columns (cycles, days, 2 + ramps) in veh h."""
    net = sim.network
    sim.reset([np.random.default_rng(int(s)) for s in seeds])
    n, nc = sim.n, net.n_cells
    cyc_h = sim.config.cycle_s / SECONDS_PER_HOUR
    length = net.cell_length_km_array
    ramp_at, split = net.ramp_interface[:nc], net.offramp_split[:nc]
    dark = np.full((n, len(net.onramps)), sim.config.cycle_s)
    rows: dict[str, list] = {"inflow": [], "outflow": [], "density": [], "lanes": [], "tts": []}
    while not sim.done.all():
        k = int(sim.k[0])
        lanes = sim.lanes_schedules[:, k, :].copy()
        rho0, oq0, origin_d = sim.rho.copy(), sim.origin_queue.copy(), sim.demand_days[:, k, 0].copy()
        out = sim.step(dark)
        ramp_q = out.ramp_flow_vehph
        q_in, q_out = np.empty((n, nc)), np.empty((n, nc))
        up = origin_d - (sim.origin_queue - oq0) / cyc_h
        for c in range(nc):
            q_in[:, c] = (up * (1.0 - split[c]) if c > 0 else up) + (ramp_q[:, ramp_at[c]] if ramp_at[c] >= 0 else 0.0)
            q_out[:, c] = q_in[:, c] - length[c] * (sim.rho[:, c] - rho0[:, c]) / cyc_h
            up = q_out[:, c]
        rows["inflow"].append(q_in)
        rows["outflow"].append(q_out)
        rows["density"].append(out.cell_occupancy_pct / 100.0 / VEHICLE_LENGTH_KM)
        rows["lanes"].append(lanes)
        rows["tts"].append(out.tts_vehh.copy())
    return {k: np.stack(v) for k, v in rows.items()}


def _persistent(flag: np.ndarray, min_run: int) -> np.ndarray:
    """``flag`` (cycles, days) kept only in runs of at least ``min_run`` consecutive cycles."""
    out = np.zeros_like(flag)
    for d in range(flag.shape[1]):
        f = flag[:, d]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], f.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a >= min_run:
                out[a:b, d] = True
    return out


def product_limit(observed: np.ndarray, broke: np.ndarray, at: Sequence[float]) -> list[float]:
    """Product-limit (Kaplan-Meier) estimate of P(breakdown flow <= q) at each q of ``at``, from
    observations (fractions of capacity) that broke down (uncensored) or not (censored)."""
    order = np.argsort(observed, kind="stable")
    q, d = observed[order], broke[order]
    n = q.size
    at_risk = n - np.arange(n)
    surv = np.cumprod(np.where(d, (at_risk - 1.0) / at_risk, 1.0))
    out = []
    for x in at:
        i = int(np.searchsorted(q, x, side="right"))
        out.append(float(1.0 - surv[i - 1]) if i > 0 else 0.0)
    return out


def measure(model: str = "ctm", network: str | None = None, scenario: str = "nominal",
            seeds: Sequence[int] = range(100, 120), metanet: dict[str, float] | None = None) -> dict[str, Any]:
    """The plant card of ``model`` on ``scenario`` over no-metering days ``seeds``: a dict with
    ``rows`` (figure, bottleneck, value, target, source, met) and the raw per-bottleneck numbers."""
    cfg = EnvConfig(scenario=scenario, network=network, plant=model, metanet=metanet, metering=False)
    sim = cfg.build(len(seeds))
    net = sim.network
    tr = run_days(sim, seeds)
    curves = plant_curves(sim)
    seg = net.cell_segment
    rc_cell = curves["critical_density"][seg]
    cap = curves["capacity"][seg] * tr["lanes"]  # (cycles, days, cells) veh/h
    dens = tr["density"]  # veh/km/lane
    flow_l = 0.5 * (tr["inflow"] + tr["outflow"]) / tr["lanes"]  # veh/h/lane
    cong = dens > CONGESTED_FACTOR * rc_cell
    cycle_min = sim.config.cycle_s / 60.0
    bns = sorted({int(c) for k in range(sim.n_cycles) for c in sim.bottleneck_cells(k)})
    nc = net.n_cells
    rows: list[dict[str, Any]] = []
    per: dict[str, dict[str, float]] = {}

    def add(key: str, where: str, value: float, fmt: str = ".2f") -> None:
        t = TARGETS[key]
        rows.append({"figure": key, "where": where, "value": value, "text": f"{value:{fmt}}" if math.isfinite(value) else "—",
                     "target": t.text, "source": t.source, "met": t.met(value)})

    for b in bns:
        if b == 0:
            continue  # no cell upstream: its queue is the origin queue
        name = f"{net.segments[seg[b]].name} (cell {b})"
        # the queue's head at the bottleneck: the queue reaches it (it or the cell upstream congested) and ends
        # there or one cell (0.5 km) downstream, where METANET's merging vehicles accelerate
        nxt = cong[:, :, b + 1] if b + 1 < nc else np.zeros_like(cong[:, :, b])
        nxt2 = cong[:, :, b + 2] if b + 2 < nc else np.zeros_like(nxt)
        head = _persistent((cong[:, :, b - 1] | cong[:, :, b]) & (~nxt | (cong[:, :, b] & ~nxt2)), WINDOW_CYCLES)
        zone_lo = max([x for x in bns if x < b], default=0)
        zone = np.arange(zone_lo, b + 1)
        queued = cong[:, :, zone].any(axis=2)
        k_head = int(head.sum())
        discharge = float(np.mean(tr["outflow"][:, :, b][head] / cap[:, :, b][head])) if k_head else float("nan")
        qc = cong[:, :, zone] & head[:, :, None]
        inner = qc & np.concatenate([cong[:, :, zone_lo - 1:zone_lo] if zone_lo else qc[:, :, :1], cong[:, :, zone[:-1]]], axis=2) \
            & cong[:, :, zone + 1]  # congested cells inside the queue (both neighbours congested): no shock in the cell
        q_speed = float(np.sum(flow_l[:, :, zone][qc]) / np.sum(dens[:, :, zone][qc])) if qc.any() else float("nan")
        q_dens = float(np.mean(dens[:, :, zone][qc])) if qc.any() else float("nan")
        slopes = []  # one regression per cell (one diagram), their median
        for i, c in enumerate(zone):
            x, y = dens[:, :, c][inner[:, :, i]], flow_l[:, :, c][inner[:, :, i]]
            if x.size > 10 and x.std() > 0.5:
                slopes.append(-np.polyfit(x, y, 1)[0])
        wave = float(np.median(slopes)) if slopes else float("nan")
        held = float(head.sum() / queued.sum()) if queued.any() else float("nan")
        # breakdown: the first head cycle of each day; its 5-min inflow before; censored days at their largest
        inflow_frac = tr["inflow"][:, :, b] / cap[:, :, b]
        kern = np.ones(WINDOW_CYCLES) / WINDOW_CYCLES
        obs, broke = [], []
        for d in range(sim.n):
            win = np.convolve(inflow_frac[:, d], kern, mode="valid")  # win[i]: cycles i .. i + 7
            on = np.flatnonzero(head[:, d])
            if on.size and on[0] >= WINDOW_CYCLES:
                obs.append(float(win[on[0] - WINDOW_CYCLES]))
                broke.append(True)
            elif not on.size:
                obs.append(float(win.max()))
                broke.append(False)
        obs_a, broke_a = np.array(obs), np.array(broke, dtype=bool)
        flows = obs_a[broke_a]
        bmin = float(flows.min()) if flows.size else float("nan")
        bmed = float(np.median(flows)) if flows.size else float("nan")
        biqr = float(np.subtract(*np.percentile(flows, [75, 25]))) if flows.size >= 4 else float("nan")
        plm = product_limit(obs_a, broke_a, (0.90, 0.95, 1.00)) if obs_a.size else [float("nan")] * 3
        per[name] = {"discharge": discharge, "head_min_per_day": k_head * cycle_min / sim.n, "queue_speed_kmh": q_speed,
                     "queue_density_vehpkmpl": q_dens, "wave_kmh": wave, "head_held": held, "breakdown_days": int(broke_a.sum()),
                     "days": sim.n, "breakdown_min": bmin, "breakdown_median": bmed, "breakdown_iqr": biqr,
                     "plm_090": plm[0], "plm_095": plm[1], "plm_100": plm[2],
                     "weibull_090": 1 - math.exp(-0.90**WEIBULL_SHAPE), "weibull_095": 1 - math.exp(-0.95**WEIBULL_SHAPE),
                     "weibull_100": 1 - math.exp(-1.0)}
        add("discharge", name, discharge)
        add("head_held", name, held)
        add("wave", name, wave, ".1f")
        vc_here = float(curves["speed_at_capacity"][seg[b - 1]])
        rows.append({"figure": "queue_speed", "where": name, "value": q_speed,
                     "text": f"{q_speed:.0f} km/h at {q_dens:.0f} veh/km/lane" if math.isfinite(q_speed) else "—",
                     "target": f"below {vc_here:.0f} km/h (speed at capacity)", "source": TARGETS["queue_speed"].source,
                     "met": (q_speed < vc_here) if math.isfinite(q_speed) else None})
        add("breakdown_min", name, bmin)
        add("breakdown_median", name, bmed)
        add("breakdown_iqr", name, biqr)
    ratio = curves["speed_at_capacity"] / curves["free_speed"]
    for key, v in (("min", float(ratio.min())), ("max", float(ratio.max()))):
        add("speed_at_capacity", f"segments ({key})", v)
    tts = tr["tts"].sum(axis=0)  # (days, columns)
    add("origin_share", "network", float(tts[:, 1].sum() / tts.sum()), ".3f")
    ran = network if network is not None else EnvConfig(scenario=scenario).network_and_scenario()[1].network
    return {"model": model, "scenario": scenario, "network": Path(ran).name if ran is not None else "the paper's",
            "seeds": [int(s) for s in seeds],
            "rows": rows, "bottlenecks": per}


def jsonable(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (valid JSON)."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


LABELS = {"discharge": "discharge / capacity while active head", "head_held": "share of queue time held at the bottleneck",
          "wave": "backward wave speed in the queue (km/h)", "queue_speed": "speed and density in its queue",
          "breakdown_min": "lowest pre-breakdown 5-min inflow / C", "breakdown_median": "median pre-breakdown 5-min inflow / C",
          "breakdown_iqr": "IQR of pre-breakdown 5-min inflows / C", "speed_at_capacity": "speed at capacity / free-flow speed",
          "origin_share": "origin queue's share of TTS"}


def markdown(card: dict[str, Any]) -> str:
    """The card as a markdown table, with the product-limit breakdown probabilities beneath."""
    from agents.seeds import format_seeds

    where = card["network"] if card["network"] == "the paper's" else f"`{card['network']}`"
    head = (f"Plant card: **{card['model']}** on `{card['scenario']}` ({where} network), no metering, "
            f"days {format_seeds(card['seeds'])}\n\n| figure | where | value | target | source | met |\n|---|---|---|---|---|---|")
    lines = [head]
    for r in card["rows"]:
        met = "—" if r["met"] is None else ("yes" if r["met"] else "**no**")
        lines.append(f"| {LABELS[r['figure']]} | {r['where']} | {r['text']} | {r['target']} | {r['source']} | {met} |")
    lines.append("\n| bottleneck | head min/day | breakdown days | P(bd) ≤ 0.90 / 0.95 / 1.00 C (product-limit) | Weibull (shape 12) |")
    lines.append("|---|---|---|---|---|")
    for name, p in card["bottlenecks"].items():
        lines.append(f"| {name} | {p['head_min_per_day']:.0f} | {p['breakdown_days']}/{p['days']} | "
                     f"{p['plm_090']:.2f} / {p['plm_095']:.2f} / {p['plm_100']:.2f} | "
                     f"{p['weibull_090']:.2f} / {p['weibull_095']:.2f} / {p['weibull_100']:.2f} |")
    return "\n".join(lines) + "\n"
