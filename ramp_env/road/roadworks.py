"""Roadworks: an overnight lane closure, published with its pick-up time, lifted late or on time (road data).

A :class:`RoadworksModel` (a scenario's ``[roadworks]`` table) says where a day's short-term work
zone may be and when its lane closure is due to be picked up. Each day the model draws a
:class:`PlannedClosure` from the **day's** generator: the segment and the published pick-up time,
which the operator has from the permit before the day starts (so a plan that knows the day knows
it too). The crews set the closure up overnight, so it is in place from the start of the horizon.
The :class:`Closure` that is actually in place is drawn from the day's **luck**: it is lifted at
the published time plus an overrun (a causal controller sees the overrun only as it happens: the
closure still in place after the published time).

**How the plants see it.** While the closure is in place, every cell of its segment runs with
``lanes x capacity_fraction`` lanes in use (fractional effective lanes, as an incident is:
:mod:`ramp_env.road.incidents`), where ``capacity_fraction`` is the work zone's capacity over the
segment's: ``(lanes - closed) x c_wz / (lanes x c)``, with ``c`` the segment diagram's capacity
per lane (veh/h/ln) and ``c_wz`` the work zone's per open lane.

**Sources.**

* Work-zone capacity: HCM 2010, Chapter 10, the capacity of a short-term freeway work zone,
  ``c_wz = (1600 + I - R) x f_HV`` pc/h/ln per open lane, the base 1600 pc/h/ln "regardless of the
  lane closure configuration" (from Krammes & Lopez 1994, TRR 1442; the same base as HCM 2000
  Chapter 22), ``I`` the adjustment for the type and intensity of work activity (-160 .. +160
  pc/h/ln), ``R`` that for entrance ramps within the zone, ``f_HV`` the heavy-vehicle factor:
  :data:`HCM2010_SHORT_TERM_WORK_ZONE_PCPHPL`. ramp-env takes ``I = 0`` (medium intensity),
  ``R = 0`` (no ramp inside the taper) and ``f_HV = 1`` (the demand is in vehicles, with no trucks
  modelled). Dixon, Hummer & Lorscheider (1996, TRR 1529) measured about 1500 veh/h/ln at urban
  North Carolina work zones under heavy work (1200 rural): the base is not optimistic.
* Short-term: MUTCD (2009) Section 6G.02: a work zone of more than one hour within a single
  daylight period; the closure here is an overnight one whose pick-up runs into the morning.
* Where, when it is due to lift, and the overrun: ASSUMPTIONS of ramp-env, stated in
  ``data/scenario_roadworks.toml`` with its sizing rule. No field statistics of pick-up overruns
  were read; agencies fine late pick-ups because they happen.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ramp_env.road.incidents import Incident
from ramp_env.road.network import Network, finite_number, model_from_table

#: HCM 2010 Chapter 10: the base capacity of a short-term freeway work zone (pc/h per open lane).
HCM2010_SHORT_TERM_WORK_ZONE_PCPHPL = 1600.0
#: HCM 2010: the range of the adjustment for the type and intensity of work activity (pc/h/ln).
WORK_INTENSITY_RANGE_PCPHPL = (-160.0, 160.0)


class PlannedClosure(Incident):
    """The day's published lane closure: on ``segment`` until its published pick-up ``end_h`` (h of
    day), ``kind`` naming the lanes closed, leaving ``capacity_fraction`` of the segment's capacity."""


class Closure(Incident):
    """The lane closure actually in place (its ``end_h`` the published one plus the overrun)."""


@dataclass(frozen=True)
class RoadworksModel:
    """Where a day's overnight lane closure is and when it is lifted (module docstring for the sources).

    ``segments``: the eligible mainline segments (drawn uniformly; empty: every segment);
    ``lanes_closed``: lanes closed (an integer below every eligible segment's lanes);
    ``pickup_window_h``: (earliest, latest) published pick-up time, h of day, uniform;
    ``base_capacity_pcphpl`` (pc/h per open lane, HCM 2010's short-term base) and
    ``work_intensity_pcphpl`` (HCM's adjustment ``I``, pc/h/ln); the overrun: exponential with mean
    ``overrun_mean_min`` (min), cut at ``max_overrun_min``.
    """

    segments: tuple[str, ...] = ()
    lanes_closed: int = 1
    pickup_window_h: tuple[float, float] = (6.25, 7.0)
    base_capacity_pcphpl: float = HCM2010_SHORT_TERM_WORK_ZONE_PCPHPL
    work_intensity_pcphpl: float = 0.0
    overrun_mean_min: float = 10.0
    max_overrun_min: float = 60.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", tuple(str(s) for s in self.segments))
        w = tuple(self.pickup_window_h)
        if len(w) != 2 or not all(finite_number(x) for x in w) or not (0.0 <= w[0] <= w[1] <= 48.0):
            raise ValueError(f"roadworks.pickup_window_h must be [earliest, latest] hours with 0 <= earliest <= latest <= 48, "
                             f"got {self.pickup_window_h!r}")
        object.__setattr__(self, "pickup_window_h", (float(w[0]), float(w[1])))
        if not (isinstance(self.lanes_closed, int) and not isinstance(self.lanes_closed, bool) and 1 <= self.lanes_closed <= 10):
            raise ValueError(f"roadworks.lanes_closed must be an integer in [1, 10], got {self.lanes_closed!r}")
        low, high = WORK_INTENSITY_RANGE_PCPHPL
        for name, lo, hi in (("base_capacity_pcphpl", 500.0, 2500.0), ("work_intensity_pcphpl", low, high),
                             ("overrun_mean_min", 0.0, 240.0), ("max_overrun_min", 0.0, 600.0)):
            v = getattr(self, name)
            if not (finite_number(v) and lo <= v <= hi):
                raise ValueError(f"roadworks.{name} must be in [{lo}, {hi}], got {v!r}")

    @property
    def work_zone_capacity_vehphpl(self) -> float:
        """The work zone's capacity per open lane (veh/h/ln; pc = veh, ``f_HV`` = 1, ``R`` = 0)."""
        return self.base_capacity_pcphpl + self.work_intensity_pcphpl

    def eligible(self, network: Network) -> tuple[str, ...]:
        """The eligible segments on ``network`` (all of them if none are named)."""
        return self.segments or tuple(network.segment_names)

    def capacity_fraction(self, network: Network, segment: str) -> float:
        """The share of ``segment``'s capacity its work zone leaves (module docstring)."""
        seg = network.segments[network.segment_index(segment)]
        return (seg.lanes - self.lanes_closed) * self.work_zone_capacity_vehphpl / (seg.lanes * seg.diagram.capacity_vehph_per_lane)

    def check(self, network: Network, start_h: float, end_h: float) -> None:
        """ValueError unless the model fits ``network`` and the horizon ``start_h`` .. ``end_h`` (h):
        known segments with more lanes than are closed and a work zone below their capacity, a
        pick-up window inside the horizon."""
        if not (start_h < self.pickup_window_h[0] and self.pickup_window_h[1] < end_h):
            raise ValueError(f"roadworks.pickup_window_h {list(self.pickup_window_h)} must lie in the horizon ({start_h}, {end_h})")
        for name in self.eligible(network):
            if name not in network.segment_names:
                raise ValueError(f"roadworks.segments: unknown segment {name!r}; valid: {list(network.segment_names)}")
            lanes = network.segments[network.segment_index(name)].lanes
            if lanes <= self.lanes_closed:
                raise ValueError(f"roadworks.lanes_closed ({self.lanes_closed}) leaves no lane open on {lanes}-lane segment {name}")
            if not 0.0 < self.capacity_fraction(network, name) < 1.0:
                raise ValueError(f"roadworks: the work zone on {name} leaves {self.capacity_fraction(network, name):.3f} of its "
                                 "capacity; it must be in (0, 1): a work zone carries less than the segment does")

    def plan(self, rng: np.random.Generator, network: Network, start_h: float) -> PlannedClosure:
        """The day's published closure from the day's generator: its segment, then its pick-up time;
        in place from ``start_h`` (the horizon's start, h)."""
        names = self.eligible(network)
        segment = names[int(rng.integers(len(names)))]
        end = float(rng.uniform(*self.pickup_window_h))
        return PlannedClosure(segment, start_h, end, f"{self.lanes_closed} lane(s) closed",
                              float(self.capacity_fraction(network, segment)))

    def realise(self, plan: PlannedClosure, rng: np.random.Generator) -> Closure:
        """The closure in place, from the day's luck: lifted after the published time by the overrun."""
        overrun = min(self.overrun_mean_min * float(rng.standard_exponential()), self.max_overrun_min)
        return Closure(plan.segment, plan.start_h, plan.end_h + overrun / 60.0, plan.kind, plan.capacity_fraction)


def roadworks_model_from_dict(data: Mapping[str, Any]) -> RoadworksModel:
    """A :class:`RoadworksModel` from a parsed ``[roadworks]`` table."""
    return model_from_table(RoadworksModel, "roadworks", data, (), ("segments", "pickup_window_h"))
