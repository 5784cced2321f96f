"""Print the demand/capacity arithmetic the shipped scenarios are sized by (Markdown).

    python scripts/size_scenarios.py [--scenario nominal,lane-drop] [--network FILE] [--demand-scale 1.0]

For each bottleneck of the scenario's network (the paper's: the merges of R1, R2, R3 and, under an
incident, the S2 lane drop): capacity, 15-min peak demand / capacity, minutes above 0.95 x capacity,
vehicles above 0.95 x capacity over the day, the peak ratio with the bottleneck's own ramp and
with every upstream ramp at minimum green, and the usable storage (before the queue override)
of the upstream ramps; then each ramp's peak demand against its minimum- and maximum-green flows.
For a scenario with an incident model (``incident``): per eligible segment and incident type, the
D/D/1 queue (veh) and its clearance (min) of a median-duration incident starting at the start
window's middle and at its end (:func:`ramp_env.road.sizing.incident_queue`, no metering). For one
with a weather model (``rain``, ``snow``): per merge and intensity class, the D/D/1 queue of a median-duration
rain spell starting at the window's start, middle and end (:func:`ramp_env.road.sizing.rain_queue`). For
one with a calendar (``calendar``): a holiday's peaks and a planned event's load on each merge
(:func:`ramp_env.road.sizing.event_load`). For one with roadworks (``roadworks``): per eligible segment,
the capacity its work zone leaves and the D/D/1 queue of a closure lifted at the published window's
start, middle and end (:func:`ramp_env.road.sizing.closure_queue`, pick-up on time, no metering).
"""

from __future__ import annotations

import argparse

from ramp_env.road.incidents import Incident
from ramp_env.road.network import load_network, paper_network
from ramp_env.road.scenarios import load_scenario
from ramp_env.road.signals import SIGNAL
from ramp_env.road.roadworks import Closure
from ramp_env.road.sizing import closure_queue, event_load, incident_queue, merge_sizing, rain_queue
from ramp_env.road.weather import Rain


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="nominal,lane-drop", help="comma-separated scenario names or TOML files")
    ap.add_argument("--network", default=None, help="network TOML file (default: the scenario's own network if it names one, else the paper's motorway)")
    ap.add_argument("--demand-scale", type=float, default=1.0, help="multiply every demand profile")
    args = ap.parse_args()
    for name in args.scenario.split(","):
        scen = load_scenario(name)
        network = args.network or scen.network  # the scenario's own network, if its file names one
        net = load_network(network) if network else paper_network()
        scen = scen.with_overrides(demand_scale=scen.demand_scale * args.demand_scale)
        print(f"\n## {scen.name} (demand x {scen.demand_scale:g})\n")
        print("| bottleneck | capacity (veh/h) | 15-min peak / capacity | min above 0.95 C | veh above 0.95 C | "
              "peak / C, own ramp at min green | peak / C, upstream ramps at min green | usable upstream storage (veh) |")
        print("|---|---|---|---|---|---|---|---|")
        segments = [r.segment for r in net.onramps] + [lc.segment for lc in scen.lane_changes]
        for seg in dict.fromkeys(segments):
            m = merge_sizing(net, scen, seg)
            g = net.segment_index(seg)
            added = g > 0 and net.segments[g].lanes > net.segments[g - 1].lanes
            label = f"{seg} ({m.ramp} merge{', added lane: no breakdown' if added else ''})" if m.ramp else f"{seg} (lane drop)"
            print(f"| {label} | {m.capacity_vehph:.0f} | {m.peak15_ratio:.3f} | {m.minutes_above_095:.0f} | "
                  f"{m.excess_above_095_veh:.0f} | {m.ratio_with_own_ramp_at_min_green:.3f} | "
                  f"{m.ratio_with_upstream_ramps_at_min_green:.3f} | {m.usable_storage_upstream_veh:.0f} |")
        print("\n| ramp | peak demand (veh/h) | minimum-green flow | maximum-green flow | storage (veh) |")
        print("|---|---|---|---|---|")
        for r in net.onramps:
            peak = scen.demand_scale * max(scen.demand.flows_vehph[r.name])
            sat = r.saturation_flow_vehph
            print(f"| {r.name} | {peak:.0f} | {sat * SIGNAL.green_min_s / SIGNAL.cycle_s:.0f} | {sat * SIGNAL.green_max_s / SIGNAL.cycle_s:.0f} | "
                  f"{r.storage_veh:.0f} |")
        if scen.incidents is not None:
            print_incidents(net, scen)
        if scen.weather is not None:
            print_rain(net, scen)
        if scen.calendar is not None:
            print_calendar(net, scen)
        if scen.roadworks is not None:
            print_roadworks(net, scen)


def print_incidents(net, scen) -> None:
    """The D/D/1 table of the scenario's median-duration incidents (module docstring)."""
    m = scen.incidents
    lo, hi = m.start_window_h
    starts = ((lo + hi) / 2.0, hi)
    print("\n| segment | type | capacity left | " + " | ".join(f"queue (veh) / clears after (min), start {s:.2f} h" for s in starts) + " |")
    print("|---|---|---|" + "---|" * len(starts))
    for seg in m.eligible(net):
        lanes = net.segments[net.segment_index(seg)].lanes
        for kind, p in m.types.items():
            if p <= 0.0:
                continue
            frac = m.capacity_available[lanes][kind]
            cells = []
            for s in starts:
                q, clear = incident_queue(net, scen, Incident(seg, s, s + m.duration_median_min / 60.0, kind, frac))
                cells.append(f"{q:.0f} / {clear:.0f}")
            print(f"| {seg} ({lanes} lanes) | {kind} (p = {p:g}) | {frac:.2f} | " + " | ".join(cells) + " |")


def print_rain(net, scen) -> None:
    """The D/D/1 table of the scenario's median-duration forecast rain spells at each merge, per
    intensity class, starting at the window's start, middle and end (no metering, no forecast error)."""
    m = scen.weather
    lo, hi = m.start_window_h
    starts = (lo, (lo + hi) / 2.0, hi)
    print("\n| merge | intensity | capacity left | " + " | ".join(f"queue (veh) / clears after (min), start {s:.2f} h" for s in starts) + " |")
    print("|---|---|---|" + "---|" * len(starts))
    for r in net.onramps:
        for kind, p in m.intensities.items():
            cells = []
            for s in starts:
                rain = Rain(s, s + m.duration_median_min / 60.0, kind, m.capacity_reduction[kind], m.speed_reduction(kind))
                q, clear = rain_queue(net, scen, r.segment, rain)
                cells.append(f"{q:.0f} / {clear:.0f}")
            print(f"| {r.segment} ({r.name}) | {kind} (p = {p:g}) | {1.0 - m.capacity_reduction[kind]:.4f} | " + " | ".join(cells) + " |")


def print_calendar(net, scen) -> None:
    """The calendar's arithmetic: a holiday's 15-min peak at each merge, and an event's load on each
    merge over its arrival window, starting at the window's start, middle and end."""
    m = scen.calendar
    lo, hi = m.event_start_window_h
    starts = (lo, (lo + hi) / 2.0, hi)
    holiday = scen.with_overrides(demand_scale=scen.demand_scale * m.holiday_scale)
    print(f"\nHoliday (demand x {m.holiday_scale:g}): 15-min peak / capacity " + ", ".join(
        f"{r.segment} {merge_sizing(net, holiday, r.segment).peak15_ratio:.3f}" for r in net.onramps))
    print("\n| merge | " + " | ".join(f"event at {s:.2f} h: mean demand / C over its arrivals, without / with it" for s in starts) + " |")
    print("|---|" + "---|" * len(starts))
    for r in net.onramps:
        cells = [" / ".join(f"{x:.3f}" for x in event_load(net, scen, r.segment, s)) for s in starts]
        print(f"| {r.segment} ({r.name}) | " + " | ".join(cells) + " |")


def print_roadworks(net, scen) -> None:
    """The D/D/1 table of the scenario's lane closures, per eligible segment, lifted on time at the
    published window's start, middle and end."""
    m = scen.roadworks
    lo, hi = m.pickup_window_h
    ends = (lo, (lo + hi) / 2.0, hi)
    print(f"\nWork zone: {m.work_zone_capacity_vehphpl:.0f} veh/h per open lane, {m.lanes_closed} lane(s) closed from "
          f"{scen.start_h:.2f} h")
    print("\n| segment | capacity left | " + " | ".join(f"queue (veh) / clears after pick-up (min), lifted {e:.2f} h" for e in ends) + " |")
    print("|---|---|" + "---|" * len(ends))
    for seg in m.eligible(net):
        frac = m.capacity_fraction(net, seg)
        cells = [" / ".join(f"{x:.0f}" for x in closure_queue(net, scen, Closure(seg, scen.start_h, e, "", frac))) for e in ends]
        lanes = net.segments[net.segment_index(seg)].lanes
        print(f"| {seg} ({lanes} lanes) | {frac:.3f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
