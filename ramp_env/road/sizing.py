"""Demand/capacity arithmetic of a scenario: how close each merge is to capacity, and what metering
could hold there. Scenarios are sized with these figures (never with a controller's result), and
the regime map plots gains against the critical merge's peak ratio.

Demand arriving at the merge into segment g (veh/h, nominal day): the origin and every on-ramp at
or upstream of g, each delayed by its free-flow travel time to g, reduced by the off-ramp splits
in between. Capacity: the segment's lanes (in use at that time) x its diagram's capacity.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ramp_env.road.incidents import Incident
from ramp_env.road.network import Network
from ramp_env.road.scenarios import ORIGIN, Scenario
from ramp_env.road.signals import SIGNAL


@dataclass(frozen=True)
class MergeSizing:
    """The arithmetic of one bottleneck (flows veh/h, ratios to its capacity, vehicles, minutes);
    ``ramp``: the on-ramp merging there, if any."""

    segment: str
    ramp: str | None
    capacity_vehph: float
    peak15_ratio: float
    minutes_above_095: float
    excess_above_095_veh: float
    ratio_with_own_ramp_at_min_green: float
    ratio_with_upstream_ramps_at_min_green: float
    usable_storage_upstream_veh: float

    def as_dict(self) -> dict:
        return asdict(self)


def arrivals_at(network: Network, scenario: Scenario, segment: str, t_h: np.ndarray,
                min_green_ramps: tuple[str, ...] = ()) -> np.ndarray:
    """Nominal-day demand (veh/h) arriving at the upstream end of ``segment`` at times ``t_h``; the
    ramps in ``min_green_ramps`` are capped at their minimum-green flow."""
    g = network.segment_index(segment)
    lengths = np.array([s.length_km for s in network.segments])
    vfree = np.array([s.diagram.free_speed_kmh for s in network.segments])
    travel_h = np.concatenate([[0.0], np.cumsum(lengths / vfree)])  # from the origin to each segment start
    keep = np.ones(len(network.segments))  # fraction of the flow entering at segment j that reaches g
    for r in network.offramps:
        j = network.segment_index(r.segment)
        if j < g:
            keep[: j + 1] *= 1.0 - r.split
    flows = scenario.demand.flows_vehph
    total = keep[0] * scenario.demand_scale * np.interp(t_h - travel_h[g], scenario.demand.times_h, flows[ORIGIN])
    for ramp in network.onramps:
        j = network.segment_index(ramp.segment)
        if j > g:
            continue
        q = scenario.demand_scale * np.interp(t_h - (travel_h[g] - travel_h[j]), scenario.demand.times_h, flows[ramp.name])
        if ramp.name in min_green_ramps:
            q = np.minimum(q, ramp.saturation_flow_vehph * SIGNAL.green_min_s / SIGNAL.cycle_s)
        total = total + keep[j] * q
    return total


def merge_sizing(network: Network, scenario: Scenario, segment: str, override_fraction: float = 0.8,
                 step_min: float = 1.0) -> MergeSizing:
    """The sizing figures of the bottleneck at the upstream end of ``segment`` (a merge, or a lane
    drop such as an incident) on the nominal day, with the lanes in use at each time."""
    g = network.segment_index(segment)
    ramps = [r for r in network.onramps if r.segment == segment]
    t = np.arange(scenario.start_h, scenario.end_h, step_min / 60.0)
    lanes = scenario.lanes_schedule(network, step_min * 60.0)[: t.size, network.first_cell[g]]
    cap = lanes * network.segments[g].diagram.capacity_vehph_per_lane
    demand = arrivals_at(network, scenario, segment, t)
    window = max(1, int(round(15.0 / step_min)))
    peak15 = float(np.max(np.convolve(demand / cap, np.ones(window) / window, mode="valid")))
    over = demand > 0.95 * cap
    upstream = tuple(r.name for r in network.onramps if network.segment_index(r.segment) <= g)
    own = arrivals_at(network, scenario, segment, t, (ramps[0].name,)) if ramps else demand
    allmin = arrivals_at(network, scenario, segment, t, upstream)
    storage = sum(r.storage_veh for r in network.onramps if r.name in upstream) * override_fraction
    return MergeSizing(segment, ramps[0].name if ramps else None, float(cap.min()), peak15, float(over.sum() * step_min),
                       float(np.sum(np.clip(demand - 0.95 * cap, 0.0, None)) * step_min / 60.0),
                       float(np.max(own / cap)), float(np.max(allmin / cap)), float(storage))


def critical_merge(network: Network, scenario: Scenario) -> MergeSizing:
    """The merge with the highest 15-min peak demand/capacity ratio."""
    merges = [merge_sizing(network, scenario, r.segment) for r in network.onramps]
    return max(merges, key=lambda m: m.peak15_ratio)


def incident_queue(network: Network, scenario: Scenario, incident, step_min: float = 1.0) -> tuple[float, float]:
    """D/D/1 arithmetic of an :class:`~ramp_env.road.incidents.Incident` on the nominal day: the largest
    queue (veh) of the arrivals at its segment against the capacity it leaves (no metering), and
    the minutes from its start until that queue has discharged (inf: not within the horizon)."""
    lanes = scenario.lanes_schedule(network, step_min * 60.0, incident)
    return capacity_loss_queue(network, scenario, incident.segment, lanes, incident.start_h, step_min)


def rain_queue(network: Network, scenario: Scenario, segment: str, rain, step_min: float = 1.0) -> tuple[float, float]:
    """D/D/1 arithmetic of a :class:`~ramp_env.road.weather.Rain` spell at ``segment`` on the nominal day,
    as :func:`incident_queue`: the largest queue (veh) and the minutes from the rain's start until it
    has discharged."""
    lanes = scenario.lanes_schedule(network, step_min * 60.0, rain)
    return capacity_loss_queue(network, scenario, segment, lanes, rain.start_h, step_min)


def closure_queue(network: Network, scenario: Scenario, closure: Incident, step_min: float = 1.0) -> tuple[float, float]:
    """D/D/1 arithmetic of a lane closure (:class:`~ramp_env.road.roadworks.Closure`) on the nominal day,
    as :func:`incident_queue`: the largest queue (veh) of the arrivals at its segment, and the minutes
    from its pick-up (``end_h``) until that queue has discharged."""
    lanes = scenario.lanes_schedule(network, step_min * 60.0, closure)
    return capacity_loss_queue(network, scenario, closure.segment, lanes, closure.end_h, step_min)


def capacity_loss_queue(network: Network, scenario: Scenario, segment: str, lanes: np.ndarray, start_h: float,
                        step_min: float = 1.0) -> tuple[float, float]:
    """The largest D/D/1 queue (veh) of the nominal arrivals at ``segment`` against the capacity of
    its first cell's lanes in use (``lanes``: a schedule at ``step_min`` steps, (steps, cells)), and
    the minutes from ``start_h`` until it has discharged (inf: not within the horizon)."""
    g = network.segment_index(segment)
    t = np.arange(scenario.start_h, scenario.end_h, step_min / 60.0)
    cap = lanes[: t.size, network.first_cell[g]] * network.segments[g].diagram.capacity_vehph_per_lane
    arrivals = arrivals_at(network, scenario, segment, t)
    queue = np.zeros(t.size)
    for k in range(1, t.size):
        queue[k] = max(0.0, queue[k - 1] + (arrivals[k - 1] - cap[k - 1]) * step_min / 60.0)
    if queue.max() <= 0.0:
        return 0.0, 0.0
    after = np.flatnonzero((t > start_h) & (queue <= 0.0))
    clear_min = float((t[after[0]] - start_h) * 60.0) if after.size else math.inf
    return float(queue.max()), clear_min


def event_load(network: Network, scenario: Scenario, segment: str, start_h: float, step_min: float = 1.0) -> tuple[float, float]:
    """A planned event of the scenario's calendar (:class:`~ramp_env.road.day_types.CalendarModel`)
    starting at ``start_h``: the mean nominal demand arriving at ``segment`` over its arrival window
    (the ``event_arrival_min`` before the start) without and with the event's traffic of the streams
    that reach ``segment`` (on-ramps at or upstream of it, and the origin), as fractions of the
    segment's capacity (travel times and off-ramp splits on the event's traffic neglected)."""
    model = scenario.calendar
    g = network.segment_index(segment)
    t = np.arange(start_h - model.event_arrival_min / 60.0, start_h, step_min / 60.0)
    base = float(arrivals_at(network, scenario, segment, t).mean())
    upstream = {"origin"} | {r.name for r in network.onramps if network.segment_index(r.segment) <= g}
    rate = model.event_vehicles / (model.event_arrival_min / 60.0) * sum(
        share for name, share in model.event_streams.items() if name in upstream)
    cap = network.segments[g].lanes * network.segments[g].diagram.capacity_vehph_per_lane
    return base / cap, (base + rate) / cap

