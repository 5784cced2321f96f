"""Weather: a morning rain or snow spell, forecast the evening before and realised with the forecast's error (road data).

A :class:`WeatherModel` (a scenario's ``[weather]`` table) says what falls (``precipitation``:
``"rain"``, or ``"snow"``; the records keep the names :class:`Rain` and :class:`RainForecast` for
either), when, how long and how hard. Each day the model draws a :class:`RainForecast` from the **day's** generator (what the
operator reads in the morning, so a plan that knows the day knows it too), then the :class:`Rain`
that actually falls from the day's **luck** (the forecast's error: when it starts and how long it
lasts; a causal controller sees it only as it falls).

**How the plants see it.** While it rains, every mainline cell runs with ``lanes x (1 - capacity
reduction)`` lanes in use (fractional effective lanes, as incidents are: capacity and the breakdown
flows of the bottlenecks scale with them, vehicles are kept), and drivers keep below ``(1 - free
speed reduction) x`` the diagram's free-flow speed (the kernel's speed-limit input, as a variable
speed limit is: it lowers the free-flow branch and leaves capacity where the diagram's speed at
capacity is below the capped speed, as on the shipped diagrams). Caveats, said openly: the lane
scaling also scales jam density, which Hranac et al. (2006, FHWA-HOP-07-073) found unaffected by
rain; the ramps' saturation flows are kept; the rain covers the whole motorway at once (a 7 km
site).

**Sources.**

* Capacity: HCM 2010, Exhibit 10-15, the average freeway capacity reductions for rain by intensity
  (> 0-0.10 in/h: 2.01 %; 0.10-0.25 in/h: 7.24 %; > 0.25 in/h: 14.13 %), as reproduced in
  FHWA-HOP-13-042 (2013), Appendix A, Table 33: :data:`HCM2010_EXHIBIT_10_15_RAIN`. Smith et al.
  (2004, TRB 83rd Annual Meeting, Hampton Roads data) found larger losses (4-10 % and 25-30 %).
* Free-flow speed: 5 % in rain of any intensity, the lower end of the 5.0-6.5 % decrease in
  operating speeds that Smith et al. (2004) found "regardless of intensity" (their FHWA abstract
  gives 3-5 %): :data:`RAIN_FREE_SPEED_REDUCTION`.
* Snow: HCM 2010, Exhibit 10-15's snow rows, the same table (> 0-0.05 in/h: 4.29 %; 0.05-0.10 in/h:
  8.66 %; 0.10-0.50 in/h: 11.04 %; > 0.50 in/h: 22.43 %): :data:`HCM2010_EXHIBIT_10_15_SNOW`. Its
  free-flow speed loss: Agarwal, Maze & Souleyrette (2005, Twin Cities freeways, the data behind
  HCM 2010's exhibit; Agarwal's Iowa State thesis) measured 11-15 % in heavy snow (> 0.5 in/h):
  13 % for that class; the lighter classes' in proportion to their capacity loss, an ASSUMPTION
  (:data:`SNOW_FREE_SPEED_REDUCTION`). Trips cancelled for snow are not modelled (Datla & Sharma,
  Alberta counts: 1-2 % fewer vehicles per cm of snowfall, a few % for a morning's spell here).
* When, how long, how hard, and the forecast's error: ASSUMPTIONS of ramp-env (the task is a
  rainy morning, as ``incident`` is a morning with an incident), stated in
  ``data/scenario_rain.toml`` with its sizing rule; the intensity mix weights heavy rain more than
  a climate does (most rain hours are light), so that the task tests weather handling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ramp_env.road.network import Network, TimeWindow, finite_number, model_from_table

#: HCM 2010 Exhibit 10-15: average freeway capacity reduction in rain, by intensity (share of capacity).
HCM2010_EXHIBIT_10_15_RAIN: Mapping[str, float] = {"light": 0.0201, "medium": 0.0724, "heavy": 0.1413}
#: The intensity classes' bounds of the exhibit (mm/h; 0.10 and 0.25 in/h).
RAIN_INTENSITY_MM_PER_H: Mapping[str, tuple[float, float]] = {"light": (0.0, 2.54), "medium": (2.54, 6.35),
                                                              "heavy": (6.35, math.inf)}
#: Smith et al. (2004): the free-flow speed lost in rain of any intensity (share).
RAIN_FREE_SPEED_REDUCTION = 0.05
#: HCM 2010 Exhibit 10-15: average freeway capacity reduction in snow, by intensity (share).
HCM2010_EXHIBIT_10_15_SNOW: Mapping[str, float] = {"light": 0.0429, "moderate": 0.0866, "heavy": 0.1104,
                                                   "very-heavy": 0.2243}
#: The snow classes' bounds of the exhibit (in/h of snowfall).
SNOW_INTENSITY_IN_PER_H: Mapping[str, tuple[float, float]] = {"light": (0.0, 0.05), "moderate": (0.05, 0.10),
                                                              "heavy": (0.10, 0.50), "very-heavy": (0.50, math.inf)}
#: The free-flow speed lost in snow by class: 13 % in very heavy snow (Agarwal et al. 2005: 11-15 %), the
#: lighter classes in proportion to their capacity loss (an assumption, module docstring).
SNOW_FREE_SPEED_REDUCTION: Mapping[str, float] = {k: 0.13 * v / HCM2010_EXHIBIT_10_15_SNOW["very-heavy"]
                                                  for k, v in HCM2010_EXHIBIT_10_15_SNOW.items()}
#: Per precipitation: the capacity lost by class (HCM 2010 Exhibit 10-15) and the free-flow speed lost
#: (one share for every class, or one per class).
PRECIPITATION: Mapping[str, tuple[Mapping[str, float], float | Mapping[str, float]]] = {
    "rain": (HCM2010_EXHIBIT_10_15_RAIN, RAIN_FREE_SPEED_REDUCTION),
    "snow": (HCM2010_EXHIBIT_10_15_SNOW, SNOW_FREE_SPEED_REDUCTION),
}


@dataclass(frozen=True)
class RainSpell(TimeWindow):
    """A rain spell from ``start_h`` to ``end_h`` (h of day) of intensity class ``intensity``, taking
    ``capacity_reduction`` of capacity and ``speed_reduction`` of the free-flow speed (shares)."""

    start_h: float
    end_h: float
    intensity: str
    capacity_reduction: float
    speed_reduction: float


class RainForecast(RainSpell):
    """The day's forecast rain spell (known from the start of the day)."""


class Rain(RainSpell):
    """The rain spell that falls (known to a causal controller only as it falls)."""

    def capacity_factors(self, t0_h: np.ndarray) -> np.ndarray:
        """Share of capacity left in each cycle starting at ``t0_h`` (cycles,)."""
        return np.where(self.active(t0_h), 1.0 - self.capacity_reduction, 1.0)

    def speed_factors(self, t0_h: np.ndarray) -> np.ndarray:
        """Share of the free-flow speed drivers keep to in each cycle starting at ``t0_h`` (cycles,)."""
        return np.where(self.active(t0_h), 1.0 - self.speed_reduction, 1.0)

    def apply(self, lanes: np.ndarray, t0_h: np.ndarray, network: Network) -> np.ndarray:
        """The lanes schedule (cycles, cells) with the rain: every cell's lanes in use times the
        share of capacity left in the cycles starting while it rains (a new array)."""
        del network  # the whole motorway: every cell
        return np.asarray(lanes, dtype=float) * self.capacity_factors(t0_h)[:, None]


@dataclass(frozen=True)
class WeatherModel:
    """When, how long and how hard a day's morning rain is, and how wrong its forecast is.

    ``start_window_h``: (earliest, latest) forecast start, h of day, uniform; ``duration_median_min``
    (min) and ``duration_log_sd`` of the lognormal forecast duration, cut at ``max_duration_min``;
    ``intensities``: probability of each intensity class (summing to 1); ``capacity_reduction``:
    share of capacity lost per class (default HCM 2010 Exhibit 10-15); ``free_speed_reduction``:
    share of the free-flow speed lost while it falls, one for every class or one per class
    (default: :data:`PRECIPITATION`'s); ``precipitation``: ``"rain"`` or ``"snow"`` (its classes:
    light, medium, heavy; light, moderate, heavy, very-heavy); the forecast's error: the rain starts
    ``start_error_sd_min`` (sd, normal) off the forecast and lasts the forecast duration times a
    lognormal factor of log-sd ``duration_error_log_sd`` (the intensity class is forecast right).
    """

    start_window_h: tuple[float, float] = (6.5, 8.5)
    duration_median_min: float = 60.0
    duration_log_sd: float = 0.5
    max_duration_min: float = 180.0
    intensities: Mapping[str, float] = field(default_factory=lambda: {"light": 0.3, "medium": 0.4, "heavy": 0.3})
    capacity_reduction: Mapping[str, float] | None = None
    free_speed_reduction: float | Mapping[str, float] | None = None
    start_error_sd_min: float = 15.0
    duration_error_log_sd: float = 0.3
    #: added after rain's references shipped: a rain model is the one it was (fingerprints omit it)
    precipitation: str = field(default="rain", metadata={"omit_at_default": True})

    def __post_init__(self) -> None:
        if self.precipitation not in PRECIPITATION:
            raise ValueError(f"weather.precipitation: unknown {self.precipitation!r}; valid: {list(PRECIPITATION)}")
        capacity, speed = PRECIPITATION[self.precipitation]
        classes = tuple(capacity)
        if self.capacity_reduction is None:
            object.__setattr__(self, "capacity_reduction", dict(capacity))
        if self.free_speed_reduction is None:
            object.__setattr__(self, "free_speed_reduction", speed if isinstance(speed, float) else dict(speed))
        w = tuple(self.start_window_h)
        if len(w) != 2 or not all(finite_number(x) for x in w) or not (0.0 <= w[0] <= w[1] <= 48.0):
            raise ValueError(f"weather.start_window_h must be [earliest, latest] hours with 0 <= earliest <= latest <= 48, "
                             f"got {self.start_window_h!r}")
        object.__setattr__(self, "start_window_h", (float(w[0]), float(w[1])))
        for name, low, high in (("duration_median_min", 1.0, 600.0), ("duration_log_sd", 0.0, 3.0),
                                ("max_duration_min", 1.0, 1440.0),
                                ("start_error_sd_min", 0.0, 240.0), ("duration_error_log_sd", 0.0, 3.0)):
            v = getattr(self, name)
            if not (finite_number(v) and low <= v <= high):
                raise ValueError(f"weather.{name} must be in [{low}, {high}], got {v!r}")
        if self.max_duration_min < self.duration_median_min:
            raise ValueError(f"weather.max_duration_min must be >= duration_median_min ({self.duration_median_min}), "
                             f"got {self.max_duration_min!r}")
        if not (finite_number(self.free_speed_reduction) or isinstance(self.free_speed_reduction, Mapping)):
            raise ValueError("weather.free_speed_reduction must be a share in [0, 0.5] or a table of one per intensity "
                             f"class, got {self.free_speed_reduction!r}")
        tables = ("intensities", "capacity_reduction") + (() if finite_number(self.free_speed_reduction) else ("free_speed_reduction",))
        for name in tables:
            table = dict(getattr(self, name))
            unknown = sorted(set(table) - set(classes))
            if unknown or not table:
                raise ValueError(f"weather.{name}: unknown or no intensity class(es) {unknown} of {self.precipitation}; "
                                 f"valid: {list(classes)}")
            object.__setattr__(self, name, table)
        p = list(self.intensities.values())
        if not all(finite_number(x) and 0.0 <= x <= 1.0 for x in p) or abs(sum(p) - 1.0) > 1e-6:
            raise ValueError(f"weather.intensities: probabilities must be in [0, 1] and sum to 1, got {self.intensities}")
        for kind in self.intensities:
            x = self.capacity_reduction.get(kind)
            if not (finite_number(x) and 0.0 <= x < 1.0):
                raise ValueError(f"weather.capacity_reduction.{kind} must be a share in [0, 1), got {x!r}")
            v = self.speed_reduction(kind)
            if not (finite_number(v) and 0.0 <= v <= 0.5):
                raise ValueError(f"weather.free_speed_reduction{'' if finite_number(self.free_speed_reduction) else '.' + kind} "
                                 f"must be in [0.0, 0.5], got {v!r}")

    def speed_reduction(self, intensity: str) -> float | None:
        """The free-flow speed lost while ``intensity`` falls (share; None for a class without one)."""
        f = self.free_speed_reduction
        return float(f) if finite_number(f) else dict(f).get(intensity)

    def check(self, start_h: float, end_h: float) -> None:
        """ValueError unless the forecast start window lies in the horizon ``start_h`` .. ``end_h`` (h)."""
        if not (start_h <= self.start_window_h[0] and self.start_window_h[1] < end_h):
            raise ValueError(f"weather.start_window_h {list(self.start_window_h)} must lie in the horizon [{start_h}, {end_h})")

    def _spell(self, cls: type, start_h: float, duration_min: float, intensity: str) -> Any:
        return cls(start_h, start_h + duration_min / 60.0, intensity, float(self.capacity_reduction[intensity]),
                   float(self.speed_reduction(intensity)))

    def forecast(self, rng: np.random.Generator) -> RainForecast:
        """The day's forecast from the day's generator: its start, duration and intensity, in that order."""
        start = float(rng.uniform(*self.start_window_h))
        duration = min(self.duration_median_min * math.exp(self.duration_log_sd * float(rng.standard_normal())),
                       self.max_duration_min)
        kinds = list(self.intensities)
        p = np.array(list(self.intensities.values()))
        kind = kinds[int(rng.choice(len(kinds), p=p / p.sum()))]
        return self._spell(RainForecast, start, duration, kind)

    def realise(self, forecast: RainForecast, rng: np.random.Generator) -> Rain:
        """The rain that falls, from the day's luck: the start's error, then the duration's, in that order."""
        start = forecast.start_h + self.start_error_sd_min / 60.0 * float(rng.standard_normal())
        duration = min(forecast.duration_min * math.exp(self.duration_error_log_sd * float(rng.standard_normal())),
                       self.max_duration_min)
        return self._spell(Rain, start, duration, forecast.intensity)


def weather_model_from_dict(data: Mapping[str, Any]) -> WeatherModel:
    """A :class:`WeatherModel` from a parsed ``[weather]`` table."""
    data = dict(data)
    if isinstance(data.get("free_speed_reduction"), Mapping):
        data["free_speed_reduction"] = dict(data["free_speed_reduction"])
    return model_from_table(WeatherModel, "weather", data, ("intensities", "capacity_reduction"), ("start_window_h",))
