"""Observation types: what the agent sees each cycle, one class per kind, every entry named.

* ``default`` (14 entries on the paper's network): occupancy/100 of each segment's detector,
  queue/storage and applied green/cycle of each ramp, the elapsed fraction of the horizon.
* ``rich`` (34): the default, plus speed/150 km/h and flow/(2500 veh/h x lanes) of each segment,
  measured arrivals/saturation flow and ramp flow/saturation flow of each ramp.

With the env option ``sensor_faults`` on (:mod:`ramp_env.task.sensor_faults`), each row ends with one
fault flag per segment's detector station (1: flagged, its readings are held values; 0 otherwise);
off, the layouts are as above. On a scenario with a weather model (:mod:`ramp_env.road.weather`), each
row then ends with four weather entries (kind ``"weather"``): the capacity share the rain (or snow)
took in the last cycle / 0.2 (0.25 for snow), and the day's forecast spell (its start and end as
fractions of the horizon, its capacity share / 0.2 or 0.25), known from the start of the day (:class:`ramp_env.task.operator_info.WeatherStation`).
On a scenario with a calendar (:mod:`ramp_env.road.day_types`), each row then ends with the day's type
(one entry per type, 1 for the day's) and an event's published start as a fraction of the horizon
(0 without an event), known from the start of the day (:class:`ramp_env.task.operator_info.CalendarBoard`).
On a scenario with roadworks (:mod:`ramp_env.road.roadworks`), each row then ends with four roadworks
entries (kind ``"roadworks"``): the capacity share the lane closure took in the last cycle (at
reset, the published one: it is in place at the start), and the published closure (its segment's
index / (segments - 1), its pick-up as a fraction of the horizon, its capacity share), known from the start of the day (:class:`ramp_env.task.operator_info.WorkZoneBoard`).
Every entry is clipped to [0, 1]. The env option ``history_cycles`` (k) stacks the rows of the
last k cycles, oldest first (:class:`ramp_env.task.history.History`), so a policy sees trends.

The layout is a list of records (:class:`ObservationEntry`: feature, subject, lag); the entry
names (``"speed/150 S4 [t]"``) are rendered from them, and readers (the PettingZoo env's local
views, the controllers reading an observation) pick entries by record, never by parsing a name.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numba import njit

from ramp_env.road.day_types import DAY_TYPES
from ramp_env.task.task_view import TaskView

if TYPE_CHECKING:
    from ramp_env.task.operator_info import WorkZoneBoard


#: Scales of the rich observation's extra features.
SPEED_SCALE_KMH = 150.0
FLOW_SCALE_VEHPH_PER_LANE = 2500.0

#: The features, as named in the entries: per segment, per ramp, and the time entry.
OCCUPANCY, SPEED, FLOW = "occupancy/100", f"speed/{SPEED_SCALE_KMH:g}", f"flow/({FLOW_SCALE_VEHPH_PER_LANE:g} lanes)"
QUEUE, GREEN, DEMAND, RAMP_FLOW = "queue/storage", "green/cycle", "demand/saturation", "ramp flow/saturation"
ELAPSED = "elapsed fraction of the horizon"
FAULT = "detector fault flag"
#: On a scenario with weather (kind ``"weather"``): the last cycle's rain (or snow) and the day's forecast,
#: the capacity shares over a scale per precipitation (HCM 2010's largest loss below it).
WEATHER_LOSS_SCALE = {"rain": 0.2, "snow": 0.25}


def weather_features(precipitation: str) -> tuple[str, str, str, str]:
    """The weather entries' features: what fell in the last cycle, the forecast's start, end and loss."""
    scale = WEATHER_LOSS_SCALE[precipitation]
    return (f"{precipitation} capacity loss/{scale:g} (last cycle)", f"forecast {precipitation} start (fraction of the horizon)",
            f"forecast {precipitation} end (fraction of the horizon)", f"forecast {precipitation} capacity loss/{scale:g}")
#: On a scenario with a calendar (kind ``"calendar"``): the day's type, one-hot, and an event's start.
DAY_TYPE, EVENT_START = "day type", "event start (fraction of the horizon; 0: no event)"
#: On a scenario with roadworks (kind ``"roadworks"``): the published lane closure and whether it is in
#: place (capacity shares as they are: a closure takes less than all of its segment's capacity).
WORK_ZONE_NOW = "lane closure capacity loss (last cycle)"
WORK_ZONE_AT = "published lane closure segment (index / (segments - 1))"
WORK_ZONE_END = "published lane closure pick-up (fraction of the horizon)"
WORK_ZONE_LOSS = "published lane closure capacity loss"
#: With the env option ``vsl``: each gantry's shown limit / the highest limit (kind ``"gantry"``).
SPEED_LIMIT = "speed limit/highest"


@dataclass(frozen=True)
class ObservationEntry:
    """One observation entry: its ``feature`` (scaled as named, e.g. ``"occupancy/100"``), its
    ``kind`` (``"segment"``, ``"ramp"``, ``"gantry"``, ``"weather"``, ``"calendar"``, ``"roadworks"`` or ``"time"``) and ``subject`` (the segment or ramp name;
    None for the time, weather, calendar and roadworks entries), and ``lag``: cycles back in a history stack (0: this cycle), None
    without one."""

    feature: str
    kind: str
    subject: str | None = None
    lag: int | None = None

    @property
    def name(self) -> str:
        """The entry's name: ``"<feature> <subject>"``, with ``" [t-lag]"`` (``" [t]"``) in a stack."""
        base = self.feature if self.subject is None else f"{self.feature} {self.subject}"
        if self.lag is None:
            return base
        return f"{base} [t-{self.lag}]" if self.lag else f"{base} [t]"


class DefaultObservation:
    """Occupancies, queues, greens and the time of day (see the module docstring)."""

    name: ClassVar[str] = "default"

    def __init__(self, task: TaskView):
        self.task = task
        net = task.network
        self.segments, self.ramps = net.segment_names, net.ramp_names
        self.storage = net.storage_veh
        self.dim = len(self.records())
        m = task.measured  # updated in place: the kernel's arguments are fixed
        self._args = (m.occupancy_pct, m.queue_veh, self.storage, m.green_s, m.cycle, 1.0 / task.cycle_s, 1.0 / task.horizon)

    def records(self) -> list[ObservationEntry]:
        """The entries of one cycle's row, in order."""
        seg = [ObservationEntry(OCCUPANCY, "segment", s) for s in self.segments]
        ramps = [ObservationEntry(f, "ramp", r) for f in (QUEUE, GREEN) for r in self.ramps]
        return seg + ramps + [ObservationEntry(ELAPSED, "time")]

    def fill(self, out: np.ndarray) -> None:
        """Write the entries into ``out`` (n, dim), clipped to [0, 1]."""
        _fill_default(out, *self._args)


class RichObservation(DefaultObservation):
    """The default plus speeds, flows, ramp arrivals and ramp flows (see the module docstring)."""

    name = "rich"

    def __init__(self, task: TaskView):
        net = task.network
        self.flow_scale = np.array([s.lanes for s in net.segments], float) * FLOW_SCALE_VEHPH_PER_LANE
        super().__init__(task)
        m = task.measured
        self._rich_args = (len(self.segments) + 2 * len(self.ramps) + 1, m.speed_kmh, 1.0 / SPEED_SCALE_KMH, m.flow_vehph,
                           self.flow_scale, m.ramp_demand_vehph, m.ramp_flow_vehph, task.ramp_saturation_vehph)

    def records(self) -> list[ObservationEntry]:
        seg = [ObservationEntry(f, "segment", s) for f in (SPEED, FLOW) for s in self.segments]
        return super().records() + seg + [ObservationEntry(f, "ramp", r) for f in (DEMAND, RAMP_FLOW) for r in self.ramps]

    def fill(self, out: np.ndarray) -> None:
        super().fill(out)
        _fill_rich(out, *self._rich_args)


class AppendedEntries:
    """An observation type with entries appended to each row: ``records`` and ``values()`` (n, k),
    e.g. the detector fault flags, the weather readings, the calendar (module docstring); clipped to [0, 1]."""

    def __init__(self, base, records: list[ObservationEntry], values):
        self.base, self.name, self._records, self._values = base, base.name, records, values
        self.segments = base.segments
        self.dim = base.dim + len(records)

    def records(self) -> list[ObservationEntry]:
        return self.base.records() + self._records

    def fill(self, out: np.ndarray) -> None:
        self.base.fill(out[:, :self.base.dim])
        np.clip(self._values(), 0.0, 1.0, out=out[:, self.base.dim:self.dim])


def fault_flags(base, faults) -> AppendedEntries:
    """``base`` with each segment's detector fault flag appended (1: flagged), read from ``faults``
    (:class:`ramp_env.task.sensor_faults.DetectorFaults`)."""
    return AppendedEntries(base, [ObservationEntry(FAULT, "segment", s) for s in base.segments], lambda: faults.flag)


def weather_entries(base, station, start_h: float, horizon_h: float) -> AppendedEntries:
    """``base`` with the weather entries appended, read from ``station``
    (:class:`ramp_env.task.operator_info.WeatherStation`): the last cycle's rain or snow, the day's forecast."""
    records = [ObservationEntry(f, "weather") for f in weather_features(station.precipitation)]
    scale = WEATHER_LOSS_SCALE[station.precipitation]

    def values() -> np.ndarray:
        f = station.forecast
        return np.column_stack([station.rain_now / scale, (f[:, :2] - start_h) / horizon_h, f[:, 2] / scale])
    return AppendedEntries(base, records, values)


def calendar_entries(base, board, start_h: float, horizon_h: float) -> AppendedEntries:
    """``base`` with the calendar entries appended, read from ``board``
    (:class:`ramp_env.task.operator_info.CalendarBoard`): the day's type (one-hot), an event's start."""
    records = [ObservationEntry(f"{DAY_TYPE} {t}", "calendar") for t in DAY_TYPES] + [ObservationEntry(EVENT_START, "calendar")]

    def values() -> np.ndarray:
        return np.column_stack([board.day_type, np.where(board.event_start_h > 0.0, (board.event_start_h - start_h) / horizon_h, 0.0)])
    return AppendedEntries(base, records, values)


def roadworks_entries(base, board: "WorkZoneBoard", start_h: float, horizon_h: float) -> AppendedEntries:
    """``base`` with the roadworks entries appended, read from ``board``
    (:class:`ramp_env.task.operator_info.WorkZoneBoard`): the closure in place, the published one."""
    records = [ObservationEntry(f, "roadworks") for f in (WORK_ZONE_NOW, WORK_ZONE_AT, WORK_ZONE_END, WORK_ZONE_LOSS)]
    last = max(1, len(base.segments) - 1)

    def values() -> np.ndarray:
        p = board.plan
        published = p[:, 2] > 0.0
        return np.column_stack([board.in_place, p[:, 0] / last, np.where(published, (p[:, 1] - start_h) / horizon_h, 0.0),
                                p[:, 2]])
    return AppendedEntries(base, records, values)


@njit(cache=True, nogil=True)
def _clip01(x: float) -> float:  # pragma: no cover - compiled by numba
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(cache=True, nogil=True)
def _fill_default(out, occupancy, queue, storage, green, k, inv_cycle, inv_horizon):  # pragma: no cover - compiled by numba
    ns, nr = occupancy.shape[1], queue.shape[1]
    for i in range(out.shape[0]):
        for g in range(ns):
            out[i, g] = _clip01(0.01 * occupancy[i, g])
        for r in range(nr):
            out[i, ns + r] = _clip01(queue[i, r] / storage[r])
            out[i, ns + nr + r] = _clip01(green[i, r] * inv_cycle)
        out[i, ns + 2 * nr] = _clip01(k[i] * inv_horizon)


@njit(cache=True, nogil=True)
def _fill_rich(out, j, speed, inv_speed, flow, flow_scale, demand, ramp_flow, saturation):  # pragma: no cover - compiled by numba
    ns, nr = speed.shape[1], demand.shape[1]
    for i in range(out.shape[0]):
        for g in range(ns):
            out[i, j + g] = _clip01(speed[i, g] * inv_speed)
            out[i, j + ns + g] = _clip01(flow[i, g] / flow_scale[g])
        for r in range(nr):
            out[i, j + 2 * ns + r] = _clip01(demand[i, r] / saturation[r])
            out[i, j + 2 * ns + nr + r] = _clip01(ramp_flow[i, r] / saturation[r])


#: The observation entries of each kind of operator reading (:data:`ramp_env.task.operator_info.READINGS`).
READING_ENTRIES = {"weather": weather_entries, "calendar": calendar_entries, "roadworks": roadworks_entries}

OBSERVATION_TYPES: dict[str, type[DefaultObservation]] = {c.name: c for c in (DefaultObservation, RichObservation)}


def stacked_records(records: list[ObservationEntry], k: int) -> list[ObservationEntry]:
    """The records of a k-row history of ``records``, oldest first (lags k - 1 .. 0); themselves for k = 1."""
    if k == 1:
        return list(records)
    return [replace(e, lag=lag) for lag in range(k - 1, -1, -1) for e in records]
