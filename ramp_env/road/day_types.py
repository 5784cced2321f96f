"""Day types of the calendar known in the morning, a workday, a holiday or a day with a planned event (road data).

A :class:`CalendarModel` (a scenario's ``[calendar]`` table) draws each day's :class:`CalendarDay`
from the **day's** generator, after its demand (the operator knows the calendar: the day's type,
and an event's published start, from the start of the day; so does a plan that knows the day):

* ``workday``: the scenario's demand as drawn;
* ``holiday``: the demand times ``holiday_scale`` (a lighter morning);
* ``event``: the demand plus an event's traffic, ``event_vehicles`` arriving uniformly over the
  ``event_arrival_min`` before its published start (drawn uniformly over ``event_start_window_h``),
  split over the streams of ``event_streams`` (shares of the mainline ``origin`` and of on-ramps).

**Sources.** The day types, their shares, the holiday scale, the event's size, timing and arrival
shape are ASSUMPTIONS of ramp-env, stated in ``data/scenario_calendar.toml`` with the sizing rule
of the event's size; no field data were read for them. What is real is the information: an
operator knows the calendar and a planned event's start ahead, as FHWA's planned-special-event
guidance has agencies plan for them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ramp_env.road.network import finite_number, model_from_table

DAY_TYPES = ("workday", "holiday", "event")


@dataclass(frozen=True)
class CalendarDay:
    """A day of the calendar: its ``day_type`` (one of :data:`DAY_TYPES`) and, on an event day,
    the event's published ``event_start_h`` (h of day; None otherwise)."""

    day_type: str
    event_start_h: float | None = None

    @property
    def type_index(self) -> int:
        """Its type's index in :data:`DAY_TYPES`."""
        return DAY_TYPES.index(self.day_type)


@dataclass(frozen=True)
class CalendarModel:
    """How likely each day type is and what it does to the demand (module docstring)."""

    day_types: Mapping[str, float] = field(default_factory=lambda: {"workday": 0.5, "holiday": 0.2, "event": 0.3})
    holiday_scale: float = 0.85
    event_vehicles: float = 1400.0
    event_arrival_min: float = 60.0
    event_start_window_h: tuple[float, float] = (8.5, 9.5)
    event_streams: Mapping[str, float] = field(default_factory=lambda: {"origin": 0.7, "R1": 0.3})

    def __post_init__(self) -> None:
        types = dict(self.day_types)
        unknown = sorted(set(types) - set(DAY_TYPES))
        if unknown or not types:
            raise ValueError(f"calendar.day_types: unknown or no day type(s) {unknown}; valid: {list(DAY_TYPES)}")
        p = list(types.values())
        if not all(finite_number(x) and 0.0 <= x <= 1.0 for x in p) or abs(sum(p) - 1.0) > 1e-6:
            raise ValueError(f"calendar.day_types: probabilities must be in [0, 1] and sum to 1, got {types}")
        object.__setattr__(self, "day_types", types)
        for name, low, high in (("holiday_scale", 0.1, 1.5), ("event_vehicles", 0.0, 20000.0),
                                ("event_arrival_min", 1.0, 600.0)):
            v = getattr(self, name)
            if not (finite_number(v) and low <= v <= high):
                raise ValueError(f"calendar.{name} must be in [{low}, {high}], got {v!r}")
        w = tuple(self.event_start_window_h)
        if len(w) != 2 or not all(finite_number(x) for x in w) or not (0.0 <= w[0] <= w[1] <= 48.0):
            raise ValueError(f"calendar.event_start_window_h must be [earliest, latest] hours with 0 <= earliest <= latest "
                             f"<= 48, got {self.event_start_window_h!r}")
        object.__setattr__(self, "event_start_window_h", (float(w[0]), float(w[1])))
        streams = dict(self.event_streams)
        shares = list(streams.values())
        if not streams or not all(finite_number(x) and 0.0 <= x <= 1.0 for x in shares) or abs(sum(shares) - 1.0) > 1e-6:
            raise ValueError(f"calendar.event_streams: shares in [0, 1] summing to 1, got {streams}")
        object.__setattr__(self, "event_streams", streams)

    def check(self, stream_names: tuple[str, ...], start_h: float, end_h: float) -> None:
        """ValueError unless the event's streams exist (``stream_names``: origin and ramps) and its
        arrivals start within the horizon ``start_h`` .. ``end_h`` (h)."""
        unknown = sorted(set(self.event_streams) - set(stream_names))
        if unknown:
            raise ValueError(f"calendar.event_streams: unknown stream(s) {unknown}; valid: {list(stream_names)}")
        lo, hi = self.event_start_window_h
        if not (start_h <= lo - self.event_arrival_min / 60.0 and hi <= end_h):
            raise ValueError(f"calendar.event_start_window_h {[lo, hi]} and its {self.event_arrival_min:g}-min arrivals "
                             f"must lie in the horizon [{start_h}, {end_h}]")

    def draw(self, rng: np.random.Generator) -> CalendarDay:
        """The day's type (and an event's start) from the day's generator: the type, then the start."""
        kinds = list(self.day_types)
        p = np.array(list(self.day_types.values()))
        kind = kinds[int(rng.choice(len(kinds), p=p / p.sum()))]
        if kind != "event":
            return CalendarDay(kind)
        return CalendarDay(kind, float(rng.uniform(*self.event_start_window_h)))

    def apply(self, demand: np.ndarray, day: CalendarDay, t_mid_h: np.ndarray, stream_names: tuple[str, ...]) -> np.ndarray:
        """The day's demand (cycles, streams; veh/h, columns ``stream_names``) on a day of ``day``'s
        type; ``t_mid_h``: each cycle's middle (h of day). A new array."""
        out = np.array(demand, dtype=float)
        if day.day_type == "holiday":
            out *= self.holiday_scale
        elif day.day_type == "event":
            arriving = (t_mid_h >= day.event_start_h - self.event_arrival_min / 60.0) & (t_mid_h < day.event_start_h)
            rate = self.event_vehicles / (self.event_arrival_min / 60.0)  # veh/h over the arrival window
            for name, share in self.event_streams.items():
                out[arriving, stream_names.index(name)] += share * rate
        return out


def calendar_model_from_dict(data: Mapping[str, Any]) -> CalendarModel:
    """A :class:`CalendarModel` from a parsed ``[calendar]`` table."""
    return model_from_table(CalendarModel, "calendar", data, ("day_types", "event_streams"), ("event_start_window_h",))
