"""Setpoint schedules: field rules that read what the operator knows beyond the detectors.

Operators run other metering plans in bad weather and on special days (FHWA's weather-responsive
traffic management and planned-special-event guidance list weather- and event-dependent
ramp-metering plans among their strategies). These are the simplest such rules for the setpoint
controllers (ALINEA, HERO): a schedule multiplies the weather- and calendar-blind setpoint by a
factor per slot, ramp and cycle (:meth:`scale`), from what the operator has at the time (the
forecast, the rain already fallen, the calendar, the published lane closure and whether it is still
in place: :mod:`ramp_env.task.operator_info`), never from what is to come.

* :class:`WeatherSchedule`: in the *wet window*, from ``lead_min`` before the forecast spell's start
  until its forecast end, or while the gauge shows rain, the setpoint is ``wet_setpoint_scale`` x.
* :class:`CalendarSchedule`: on a holiday ``holiday_setpoint_scale`` x all day; on an event day
  ``event_setpoint_scale`` x from ``lead_min`` before the event's published start until it.
* :class:`RoadworksSchedule`: at the ramps merging at or upstream of the published lane closure's
  segment (whose traffic passes the work zone), ``closure_setpoint_scale`` x while the closure is
  in place and for ``hold_min`` after its published pick-up (its queue takes time to discharge).

Their knobs are tuned on validation days (``ramp-env tune --policy hero-weather --task rain``,
``--policy hero-calendar --task calendar``, ``--policy hero-roadworks --task roadworks``) with the controller's own parameters fixed at its
shipped tuning for the task, so at the defaults (every scale 1) it is the tuned controller itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from baselines.alinea import SetpointController
from baselines.base import ControllerContext, Measurements
from ramp_env.road.day_types import DAY_TYPES


class _Ranged:
    """A schedule whose knobs must lie in ``RANGES`` (name: (low, high)), checked at construction."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {}

    def __post_init__(self) -> None:
        for name, (low, high) in self.RANGES.items():
            value = getattr(self, name)
            if not (low <= value <= high):
                raise ValueError(f"{name} must be in [{low}, {high}], got {value!r}")


@dataclass(frozen=True)
class WeatherSchedule(_Ranged):
    """``wet_setpoint_scale``: the setpoint in the wet window as a multiple of the weather-blind one;
    ``lead_min``: how long before the forecast start the wet window opens (min)."""

    wet_setpoint_scale: float = 1.0
    lead_min: float = 0.0
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"wet_setpoint_scale": (0.3, 2.0), "lead_min": (0.0, 180.0)}

    def wet(self, m: Measurements) -> np.ndarray:
        """Which rows are in the wet window now (n,); ValueError without the weather readings."""
        if m.weather_forecast is None or m.time_h is None or m.weather_capacity_loss is None:
            raise ValueError("a weather-responsive controller reads the info's rain_forecast and rain_capacity_loss (or "
                             "snow_*) and time_h: run it on a scenario with weather, from the env's info")
        f = m.weather_forecast
        forecast = (f[:, 2] > 0.0) & (m.time_h >= f[:, 0] - self.lead_min / 60.0) & (m.time_h < f[:, 1])
        return forecast | (m.weather_capacity_loss > 0.0)

    def scale(self, m: Measurements, ctx: ControllerContext) -> np.ndarray:
        """The setpoint's factor per row and ramp now (n, ramps)."""
        return np.repeat(np.where(self.wet(m), self.wet_setpoint_scale, 1.0)[:, None], ctx.n_ramps, axis=1)


@dataclass(frozen=True)
class CalendarSchedule(_Ranged):
    """``holiday_setpoint_scale``: the setpoint on a holiday as a multiple of the calendar-blind one;
    ``event_setpoint_scale`` that multiple on an event day from ``lead_min`` (min) before the event's
    published start until it (when its traffic arrives)."""

    holiday_setpoint_scale: float = 1.0
    event_setpoint_scale: float = 1.0
    lead_min: float = 60.0
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"holiday_setpoint_scale": (0.3, 2.0),
                                                         "event_setpoint_scale": (0.3, 2.0), "lead_min": (0.0, 240.0)}

    def scale(self, m: Measurements, ctx: ControllerContext) -> np.ndarray:
        """The setpoint's factor per row and ramp now (n, ramps); ValueError without the calendar readings."""
        if m.day_type is None or m.event_start_h is None or m.time_h is None:
            raise ValueError("a calendar-aware controller reads the info's day_type, event_start_h and time_h: run it on "
                             "a scenario with a calendar, from the env's info")
        holiday, event = m.day_type[:, DAY_TYPES.index("holiday")] > 0.5, m.day_type[:, DAY_TYPES.index("event")] > 0.5
        window = event & (m.time_h >= m.event_start_h - self.lead_min / 60.0) & (m.time_h < m.event_start_h)
        factor = np.where(holiday, self.holiday_setpoint_scale, np.where(window, self.event_setpoint_scale, 1.0))
        return np.repeat(factor[:, None], ctx.n_ramps, axis=1)


@dataclass(frozen=True)
class RoadworksSchedule(_Ranged):
    """``closure_setpoint_scale``: the setpoint of the ramps whose traffic passes the published lane
    closure (merging at or upstream of its segment) as a multiple of the blind one, while it is in
    place and until ``hold_min`` (min) after its published pick-up."""

    closure_setpoint_scale: float = 1.0
    hold_min: float = 0.0
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"closure_setpoint_scale": (0.3, 2.0), "hold_min": (0.0, 240.0)}

    def scale(self, m: Measurements, ctx: ControllerContext) -> np.ndarray:
        """The setpoint's factor per row and ramp now (n, ramps); ValueError without the roadworks readings."""
        if m.work_zone_plan is None or m.work_zone_loss is None or m.time_h is None:
            raise ValueError("a roadworks-aware controller reads the info's work_zone_plan, work_zone_loss and time_h: "
                             "run it on a scenario with roadworks, from the env's info")
        plan = m.work_zone_plan
        window = (m.work_zone_loss > 0.0) | ((plan[:, 2] > 0.0) & (m.time_h < plan[:, 1] + self.hold_min / 60.0))
        passes = ctx.segment[None, :] <= plan[:, :1]  # the ramp merges at or upstream of the closure
        return np.where(window[:, None] & passes, self.closure_setpoint_scale, 1.0)


def with_schedule(controller: SetpointController,
                  schedule: WeatherSchedule | CalendarSchedule | RoadworksSchedule) -> SetpointController:
    """``controller`` with the setpoint ``schedule`` (the same object)."""
    controller.schedule = schedule
    return controller
