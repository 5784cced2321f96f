"""What the operator knows beyond the detectors (task layer), per slot: the calendar
(:class:`CalendarBoard`: the day's type and a planned event's start, from the start of the day),
the weather (:class:`WeatherStation`: the day's rain forecast from the start of the day, and the
rain that fell in the last cycle, a rain gauge at the site) and the roadworks
(:class:`WorkZoneBoard`: the published lane closure, and whether it was still in place in the last
cycle, as the crews report it).

The forecast (:class:`ramp_env.road.weather.RainForecast`) is the day's, drawn with its demand; the rain
that falls (:class:`ramp_env.road.weather.Rain`) is the day's luck and is read only once it has fallen:
at each step the station reports the capacity share the rain took in the cycle just run (0 when it
was dry), never when the rain will start or stop. Likewise the lane closure's published pick-up
is the day's; its overrun is luck, read only as it happens (the closure still in place).

Each kind is one :class:`OperatorReading` (registered in :data:`READINGS` by the scenario field it
reads): reset from the simulator's records of the day, read after each cycle, and its info keys;
:func:`readings_for` builds those a scenario has. The task loops over them; the observation
entries of each kind are :data:`ramp_env.task.observations.READING_ENTRIES`'.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ramp_env.road.day_types import DAY_TYPES
from ramp_env.units import SECONDS_PER_HOUR


class OperatorReading:
    """One kind of what the operator knows, for ``n`` slots (subclasses: one per kind).

    :meth:`reset` reads a new day's records from the simulator, :meth:`step` what the cycle just run
    showed (nothing by default: known from the start of the day), :meth:`info` the info keys (arrays
    over slots, the object's own; :meth:`info_arrays` and :meth:`info_row` copy them)."""

    #: the scenario field it reads (``"weather"``, ``"calendar"``, ``"roadworks"``)
    kind: ClassVar[str] = ""

    def reset(self, idx: np.ndarray, sim: Any) -> None:
        raise NotImplementedError

    def step(self, rows: np.ndarray, time_of_day_h: np.ndarray) -> None:
        """Read slots ``rows`` after a cycle (``time_of_day_h`` (n,): the time at its end, h)."""

    def info(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def info_arrays(self) -> dict[str, np.ndarray]:
        """The info keys over slots, as new arrays."""
        return {k: v.copy() for k, v in self.info().items()}

    def info_row(self, i: int) -> dict[str, Any]:
        """Slot ``i``'s info keys: a vector as a new array, a scalar as NumPy float64."""
        return {k: (np.float64(v[i]) if v.ndim == 1 else v[i].copy()) for k, v in self.info().items()}


def _in_window(window: np.ndarray, rows: np.ndarray, time_of_day_h: np.ndarray, cycle_h: float) -> np.ndarray:
    """Each row's share (``window``'s third column) where the cycle just run started within its
    [start_h, end_h) (its first two columns), else 0: what a site reports after a cycle."""
    t = time_of_day_h[rows] - cycle_h  # the start of the cycle just run
    w = window[rows]
    return np.where((t >= w[:, 0] - 1e-9) & (t < w[:, 1] - 1e-9), w[:, 2], 0.0)


class CalendarBoard(OperatorReading):
    """The calendar of ``n`` slots of a simulator whose scenario has one: ``day_type`` (n, types)
    one-hot over :data:`ramp_env.road.day_types.DAY_TYPES` (all 0 on a day drawn without a calendar, e.g.
    the nominal day) and ``event_start_h`` (n,) an event's published start (h of day; 0 without one)."""

    kind = "calendar"

    def __init__(self, n: int, cycle_s: float, scenario: Any, network: Any) -> None:
        self.day_type = np.zeros((n, len(DAY_TYPES)))
        self.event_start_h = np.zeros(n)

    def reset(self, idx: np.ndarray, sim: Any) -> None:
        """New days in slots ``idx``: their calendar days (the simulator's records, None without one)."""
        for i in idx:
            day = sim.calendar_days[i]
            self.day_type[i] = 0.0
            self.event_start_h[i] = 0.0
            if day is not None:
                self.day_type[i, day.type_index] = 1.0
                self.event_start_h[i] = day.event_start_h or 0.0

    def info(self) -> dict[str, np.ndarray]:
        return {"day_type": self.day_type, "event_start_h": self.event_start_h}


class WeatherStation(OperatorReading):
    """The weather readings of ``n`` slots of a simulator whose scenario has a weather model.

    ``forecast`` (n, 3): [start_h, end_h (h of day), capacity reduction (share)] of each slot's
    forecast spell (zeros on a day drawn without weather, e.g. the nominal day); ``rain_now`` (n,):
    the capacity share the rain (or snow) took in the last cycle (0 at reset and when dry);
    ``precipitation`` (``"rain"`` or ``"snow"``) names the info keys and observation entries.
    """

    kind = "weather"

    def __init__(self, n: int, cycle_s: float, scenario: Any, network: Any) -> None:
        self.precipitation = scenario.weather.precipitation
        self.forecast = np.zeros((n, 3))
        self.rain_now = np.zeros(n)
        self._cycle_h = cycle_s / SECONDS_PER_HOUR
        self._spell = np.zeros((n, 3))  # the falling rain's [start_h, end_h, reduction]: read only once fallen

    def reset(self, idx: np.ndarray, sim: Any) -> None:
        """New days in slots ``idx``: their forecasts and rains (the simulator's records, None when dry)."""
        for i in idx:
            f, r = sim.forecasts[i], sim.rains[i]
            self.forecast[i] = (f.start_h, f.end_h, f.capacity_reduction) if f is not None else 0.0
            self._spell[i] = (r.start_h, r.end_h, r.capacity_reduction) if r is not None else 0.0
        self.rain_now[idx] = 0.0

    def step(self, rows: np.ndarray, time_of_day_h: np.ndarray) -> None:
        """Read the gauge in slots ``rows`` after a cycle."""
        self.rain_now[rows] = _in_window(self._spell, rows, time_of_day_h, self._cycle_h)

    def info(self) -> dict[str, np.ndarray]:
        p = self.precipitation
        return {f"{p}_capacity_loss": self.rain_now, f"{p}_forecast": self.forecast}


class WorkZoneBoard(OperatorReading):
    """The roadworks readings of ``n`` slots of a simulator whose scenario has roadworks.

    ``plan`` (n, 3): [segment index, published pick-up (h of day), capacity share the closure takes]
    of each slot's published closure (zeros on a day drawn without one, e.g. the nominal day), known
    from the start of the day; ``in_place`` (n,): the capacity share the closure took in the last
    cycle (0 once lifted); at reset, the published one (the closure is in place at the start).
    """

    kind = "roadworks"

    def __init__(self, n: int, cycle_s: float, scenario: Any, network: Any) -> None:
        self.plan = np.zeros((n, 3))
        self.in_place = np.zeros(n)
        self._cycle_h = cycle_s / SECONDS_PER_HOUR
        self._segment_index = network.segment_index
        self._actual = np.zeros((n, 3))  # the closure's [start_h, end_h, share]: read only as it happens

    def reset(self, idx: np.ndarray, sim: Any) -> None:
        """New days in slots ``idx``: their published and actual closures (the simulator's records)."""
        for i in idx:
            p, c = sim.closure_plans[i], sim.closures[i]
            self.plan[i] = (self._segment_index(p.segment), p.end_h, 1.0 - p.capacity_fraction) if p is not None else 0.0
            self._actual[i] = (c.start_h, c.end_h, 1.0 - c.capacity_fraction) if c is not None else 0.0
        self.in_place[idx] = self.plan[idx, 2]

    def step(self, rows: np.ndarray, time_of_day_h: np.ndarray) -> None:
        """Read the site in slots ``rows`` after a cycle."""
        self.in_place[rows] = _in_window(self._actual, rows, time_of_day_h, self._cycle_h)

    def info(self) -> dict[str, np.ndarray]:
        return {"work_zone_plan": self.plan, "work_zone_loss": self.in_place}


#: The kinds, by the scenario field each reads, in the order their entries end an observation row.
READINGS: dict[str, type[OperatorReading]] = {c.kind: c for c in (WeatherStation, CalendarBoard, WorkZoneBoard)}


def readings_for(scenario: Any, network: Any, n: int, cycle_s: float) -> dict[str, OperatorReading]:
    """The readings of the kinds ``scenario`` has (a model in the field of that name), for ``n`` slots."""
    return {kind: cls(n, cycle_s, scenario, network) for kind, cls in READINGS.items() if getattr(scenario, kind) is not None}
