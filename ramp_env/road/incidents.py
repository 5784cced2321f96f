"""Incidents: one random capacity-reducing incident per day on a mainline segment (road data).

An :class:`IncidentModel` (a scenario's ``[incidents]`` table) says where, when, for how long and
how badly; :meth:`IncidentModel.draw` draws one :class:`Incident` per day from the day's
generator (after the demand day and the breakdown flows, so that a scenario without incidents
draws exactly what it drew before); :meth:`Incident.apply` writes it into the lanes schedule.

**How the plants see it: fractional effective lanes.** While the incident is active, every cell
of its segment runs with ``lanes x capacity_fraction`` lanes in use (e.g. 3 x 0.49 = 1.47 with
one of three lanes blocked). Both plants already scale capacity, jam density and METANET's
per-lane density with the lanes in use and keep the vehicles (densities in veh/km stay), so the
incident needs no kernel change and conserves vehicles by construction; a cell with fewer lanes
in use than the one upstream is a bottleneck to both (the CTM plant's stochastic breakdown and
capacity drop, METANET's lane-drop speed term), which is what a blocked lane is. So every
incident, a shoulder disablement (0.99) included, makes its segment a breakdown-eligible
bottleneck while it is on (rubbernecking: HCM's 1 % loss), and on the CTM plant a breakdown there
persists after the incident until its queue has dissolved (the plant's recovery hysteresis). A
separate capacity-factor input would have scaled only capacity, leaving jam density and the
breakdown logic to be taught about incidents in each kernel. Caveat: the incident zone's detector
occupancy is the density over the effective lanes (the open lanes fill up, the detectors see it).

**Sources.**

* Severity: HCM 2010, Exhibit 10-17, "Proportion of freeway segment capacity available under
  incident conditions" (by directional lanes 2-8 and incident type), as reproduced in FHWA-HOP-13-042
  (2013), Appendix C, Table 40: :data:`HCM2010_EXHIBIT_10_17`.
* Duration: lognormal, the form Golob, Recker & Leonard (1987, Accident Analysis & Prevention
  19(5), 375-395) found for freeway accident durations in Los Angeles (log-normal within
  homogeneous groups of incidents); Giuliano (1989, Transportation Research A 23(5), 387-396)
  analysed durations on a Los Angeles freeway by type (accidents a small share of incidents but
  longer). The default median (30 min) and log-sd (0.7) are an ASSUMPTION of ramp-env chosen as
  typical of such studies, not values read off their tables (not verified against them here).
* Type mix (:data:`DEFAULT_TYPE_MIX`): an ASSUMPTION of ramp-env, stated openly; field data
  (Giuliano 1989) have most incidents on the shoulder and few accidents, this mix weights lane
  blockages more heavily so that the task tests incident handling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ramp_env.road.network import Network, TimeWindow, finite_number, no_unknown_keys

#: HCM 2010 Exhibit 10-17: share of the segment's capacity left, by directional lanes and type.
HCM2010_EXHIBIT_10_17: Mapping[int, Mapping[str, float]] = {
    2: {"shoulder-disablement": 0.95, "shoulder-accident": 0.81, "one-lane-blocked": 0.35, "two-lanes-blocked": 0.00},
    3: {"shoulder-disablement": 0.99, "shoulder-accident": 0.83, "one-lane-blocked": 0.49, "two-lanes-blocked": 0.17,
        "three-lanes-blocked": 0.00},
    4: {"shoulder-disablement": 0.99, "shoulder-accident": 0.85, "one-lane-blocked": 0.58, "two-lanes-blocked": 0.25,
        "three-lanes-blocked": 0.13},
    5: {"shoulder-disablement": 0.99, "shoulder-accident": 0.87, "one-lane-blocked": 0.65, "two-lanes-blocked": 0.40,
        "three-lanes-blocked": 0.20},
    6: {"shoulder-disablement": 0.99, "shoulder-accident": 0.89, "one-lane-blocked": 0.71, "two-lanes-blocked": 0.50,
        "three-lanes-blocked": 0.26},
    7: {"shoulder-disablement": 0.99, "shoulder-accident": 0.91, "one-lane-blocked": 0.75, "two-lanes-blocked": 0.57,
        "three-lanes-blocked": 0.36},
    8: {"shoulder-disablement": 0.99, "shoulder-accident": 0.93, "one-lane-blocked": 0.78, "two-lanes-blocked": 0.63,
        "three-lanes-blocked": 0.41},
}
INCIDENT_TYPES = ("shoulder-disablement", "shoulder-accident", "one-lane-blocked", "two-lanes-blocked",
                  "three-lanes-blocked")
#: Probability of each incident type (an assumption, module docstring).
DEFAULT_TYPE_MIX: Mapping[str, float] = {"shoulder-disablement": 0.4, "shoulder-accident": 0.2,
                                         "one-lane-blocked": 0.3, "two-lanes-blocked": 0.1}


@dataclass(frozen=True)
class Incident(TimeWindow):
    """One drawn incident: on ``segment`` from ``start_h`` to ``end_h`` (h of day), of type ``kind``,
    leaving ``capacity_fraction`` of the segment's capacity (its lanes in use times this share)."""

    segment: str
    start_h: float
    end_h: float
    kind: str
    capacity_fraction: float

    def apply(self, lanes: np.ndarray, t0_h: np.ndarray, network: Network) -> np.ndarray:
        """The lanes schedule (cycles, cells) with the incident: its segment's lanes in use times
        ``capacity_fraction`` in the cycles starting while it is on (a new array)."""
        out = np.array(lanes, dtype=float)
        cells = network.cell_segment == network.segment_index(self.segment)
        out[np.ix_(self.active(t0_h), cells)] *= self.capacity_fraction
        return out


@dataclass(frozen=True)
class IncidentModel:
    """Where, when, how long and how bad a day's incident is (module docstring for the sources).

    ``segments``: the eligible mainline segments (drawn uniformly; empty: every segment);
    ``start_window_h``: (earliest, latest) start, h of day, drawn uniformly; ``duration_median_min``
    (min) and ``duration_log_sd`` (sd of the log duration) of the lognormal duration, cut at
    ``max_duration_min``; ``types``: probability of each incident type (summing to 1);
    ``capacity_available``: share of capacity left by directional lanes and type (default: HCM 2010
    Exhibit 10-17).
    """

    segments: tuple[str, ...] = ()
    start_window_h: tuple[float, float] = (6.5, 9.0)
    duration_median_min: float = 30.0
    duration_log_sd: float = 0.7
    max_duration_min: float = 180.0
    types: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_TYPE_MIX))
    capacity_available: Mapping[int, Mapping[str, float]] = field(default_factory=lambda: HCM2010_EXHIBIT_10_17)

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", tuple(self.segments))
        w = tuple(self.start_window_h)
        if len(w) != 2 or not all(finite_number(x) for x in w) or not (0.0 <= w[0] <= w[1] <= 48.0):
            raise ValueError(f"incidents.start_window_h must be [earliest, latest] hours with 0 <= earliest <= latest <= 48, "
                             f"got {self.start_window_h!r}")
        object.__setattr__(self, "start_window_h", (float(w[0]), float(w[1])))
        for name, low, high in (("duration_median_min", 1.0, 600.0), ("duration_log_sd", 0.0, 3.0),
                                ("max_duration_min", 1.0, 1440.0)):
            v = getattr(self, name)
            if not (finite_number(v) and low <= v <= high):
                raise ValueError(f"incidents.{name} must be in [{low}, {high}], got {v!r}")
        if self.max_duration_min < self.duration_median_min:
            raise ValueError(f"incidents.max_duration_min must be >= duration_median_min ({self.duration_median_min}), "
                             f"got {self.max_duration_min!r}")
        unknown = sorted(set(self.types) - set(INCIDENT_TYPES))
        if unknown or not self.types:
            raise ValueError(f"incidents.types: unknown or no incident type(s) {unknown}; valid: {list(INCIDENT_TYPES)}")
        p = list(self.types.values())
        if not all(finite_number(x) and 0.0 <= x <= 1.0 for x in p) or abs(sum(p) - 1.0) > 1e-6:
            raise ValueError(f"incidents.types: probabilities must be in [0, 1] and sum to 1, got {dict(self.types)}")
        table = {}
        for lanes, row in self.capacity_available.items():
            if not (isinstance(lanes, int) and 1 <= lanes <= 20):
                raise ValueError(f"incidents.capacity_available: lanes must be integers in [1, 20], got {lanes!r}")
            bad = sorted(set(row) - set(INCIDENT_TYPES))
            if bad:
                raise ValueError(f"incidents.capacity_available[{lanes}]: unknown type(s) {bad}; valid: {list(INCIDENT_TYPES)}")
            for kind, x in row.items():
                if not (finite_number(x) and 0.0 <= x <= 1.0):
                    raise ValueError(f"incidents.capacity_available[{lanes}].{kind} must be a share in [0, 1], got {x!r}")
            table[lanes] = dict(row)
        object.__setattr__(self, "capacity_available", table)

    def eligible(self, network: Network) -> tuple[str, ...]:
        """The eligible segments on ``network`` (all of them if none are named)."""
        return self.segments or tuple(network.segment_names)

    def check(self, network: Network, start_h: float, end_h: float) -> None:
        """ValueError unless the model fits ``network`` and the horizon ``start_h`` .. ``end_h`` (h): known
        segments, a start window inside the horizon, and for every segment and possible type a share
        of capacity in the table that is above 0 (a fully closed motorway has no lanes to run on)."""
        if not (start_h <= self.start_window_h[0] and self.start_window_h[1] < end_h):
            raise ValueError(f"incidents.start_window_h {list(self.start_window_h)} must lie in the horizon [{start_h}, {end_h})")
        for name in self.eligible(network):
            if name not in network.segment_names:
                raise ValueError(f"incidents.segments: unknown segment {name!r}; valid: {list(network.segment_names)}")
            lanes = network.segments[network.segment_index(name)].lanes
            row = self.capacity_available.get(lanes)
            if row is None:
                raise ValueError(f"incidents.capacity_available has no row for {lanes} lanes (segment {name}); "
                                 f"rows: {sorted(self.capacity_available)}")
            for kind, p in self.types.items():
                if p > 0.0 and not row.get(kind, 0.0) > 0.0:
                    raise ValueError(f"incidents: type {kind!r} leaves no capacity on {lanes}-lane segment {name} "
                                     f"(capacity_available {row.get(kind)}); give it probability 0 or exclude the segment")

    def draw(self, rng: np.random.Generator, network: Network) -> Incident:
        """One day's incident from ``rng``: its segment, start, duration and type, in that order."""
        names = self.eligible(network)
        segment = names[int(rng.integers(len(names)))]
        start = float(rng.uniform(*self.start_window_h))
        duration = min(self.duration_median_min * math.exp(self.duration_log_sd * float(rng.standard_normal())),
                       self.max_duration_min)
        kinds = list(self.types)
        kind = kinds[int(rng.choice(len(kinds), p=np.array(list(self.types.values())) / sum(self.types.values())))]
        lanes = network.segments[network.segment_index(segment)].lanes
        return Incident(segment, start, start + duration / 60.0, kind, float(self.capacity_available[lanes][kind]))


def incident_model_from_dict(data: Mapping[str, Any]) -> IncidentModel:
    """An :class:`IncidentModel` from a parsed ``[incidents]`` table (``capacity_available`` keyed by
    lanes as strings, TOML's keys)."""
    no_unknown_keys("incidents", data, set(IncidentModel.__dataclass_fields__))
    data = dict(data)
    if "capacity_available" in data:
        table = {}
        for key, row in dict(data["capacity_available"]).items():
            try:
                table[int(key)] = dict(row)
            except (TypeError, ValueError):
                raise ValueError(f"incidents.capacity_available: keys are lane counts, got {key!r}") from None
        data["capacity_available"] = table
    if "types" in data:
        data["types"] = dict(data["types"])
    if "segments" in data:
        data["segments"] = tuple(str(s) for s in data["segments"])
    if "start_window_h" in data:
        data["start_window_h"] = tuple(data["start_window_h"])
    return IncidentModel(**data)
