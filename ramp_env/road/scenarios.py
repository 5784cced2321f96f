"""Scenarios: time-varying demand (veh/h), seeded day-to-day variation, lane changes.

Scenario TOML schema::

    name = "nominal"
    network = "net.toml"     # optional: the network file it runs on (relative to this file)
    start_h = 6.0            # time of day at the start of the episode (h)
    end_h = 10.0             # ... and at its end (h); the horizon is whole 40 s cycles
    demand_scale = 1.0       # optional: every profile multiplied by this factor
    [demand]                 # piecewise-linear profiles, veh/h, at times_h (h of day)
    times_h = [6.0, 7.0, ...]
    origin = [...]           # mainline demand at the upstream end
    R1 = [...]               # one list per on-ramp, by name
    # or: csv = "demand.csv" with columns time_h, origin, R1, ... (relative to the TOML file)
    [variation]              # day-to-day variation drawn from a numpy Generator
    scale_sd = 0.05          # relative sd of the day's overall demand scale
    shift_sd_min = 10.0      # sd of the day's peak timing shift (min)
    noise_sd = 0.05          # relative sd of per-cycle noise, AR(1) in time
    noise_corr = 0.8         # AR(1) correlation of the noise from one cycle to the next
    noise_source = "day"     # optional: "day" (the noise is the day's, as its scale and shift) or "luck"
                             # (drawn anew for each luck draw >= 1 of the day: ramp_env.task.draws.noise_generator)
    [[lane_changes]]         # the paper's "sudden change"
    segment = "S2"
    lanes = 2
    start_h = 6.0            # optional, default: whole horizon
    end_h = 10.0
    [initial_state]          # optional, one value per cell; default: the free-flow equilibrium of the first cycle's demand
    density_vehpkmpl = [...] # veh/km/lane, in [0, rho_max = 1 / vehicle length]
    speed_kmh = [...]        # optional, km/h (METANET's speeds; default its equilibrium speed of that density)
    [incidents]              # optional: one random incident a day (ramp_env.road.incidents, sources there)
    segments = ["S2", ...]   # eligible mainline segments, drawn uniformly (default: all)
    start_window_h = [6.5, 9.0]  # the start is uniform over this window (h of day, inside the horizon)
    duration_median_min = 30.0   # lognormal duration: median (min, in [1, 600]) ...
    duration_log_sd = 0.7        # ... and sd of its log (in [0, 3]), cut at max_duration_min (default 180)
    types = {shoulder-disablement = 0.4, one-lane-blocked = 0.6}  # probabilities summing to 1
    # capacity_available = {"3" = {one-lane-blocked = 0.49, ...}, ...}  # default: HCM 2010 Exhibit 10-17
    [weather]                # optional: a forecast morning rain (or snow) spell a day (ramp_env.road.weather, sources there)
    precipitation = "rain"       # or "snow" (its classes: light, moderate, heavy, very-heavy; HCM 2010 Exhibit 10-15)
    start_window_h = [6.5, 8.5]  # the forecast start is uniform over this window (h of day, inside the horizon)
    duration_median_min = 60.0   # lognormal forecast duration: median (min) and sd of its log, cut at max_duration_min
    intensities = {light = 0.3, medium = 0.4, heavy = 0.3}  # probabilities summing to 1
    start_error_sd_min = 15.0    # the forecast's error: start (sd, min) and duration (log-sd duration_error_log_sd)
    # capacity_reduction = {light = 0.0201, ...}  # default: HCM 2010 Exhibit 10-15; free_speed_reduction = 0.05
    [calendar]               # optional: the day's type, known in the morning (ramp_env.road.day_types)
    day_types = {workday = 0.5, holiday = 0.2, event = 0.3}  # probabilities summing to 1
    holiday_scale = 0.85         # a holiday's demand, x the day's
    event_vehicles = 1400.0      # an event's traffic (veh), arriving uniformly over event_arrival_min before its start
    event_start_window_h = [8.5, 9.5]  # the published start, uniform (h of day)
    [roadworks]              # optional: an overnight lane closure, its pick-up published (ramp_env.road.roadworks)
    segments = ["S4", ...]   # eligible mainline segments, drawn uniformly (default: all)
    lanes_closed = 1             # lanes closed; the work zone carries 1600 pc/h per open lane (HCM 2010)
    pickup_window_h = [6.25, 7.0]  # the published pick-up, uniform (h of day, inside the horizon)
    overrun_mean_min = 10.0      # the pick-up's overrun: exponential (mean, min), cut at max_overrun_min
    event_streams = {origin = 0.7, R1 = 0.3}  # the event traffic's shares by stream
"""

from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numba import njit

from ramp_env.road.incidents import Incident, IncidentModel, incident_model_from_dict
from ramp_env.road.day_types import CalendarModel, calendar_model_from_dict
from ramp_env.road.roadworks import RoadworksModel, roadworks_model_from_dict
from ramp_env.road.weather import Rain, WeatherModel, weather_model_from_dict
from ramp_env.road.network import Network, no_unknown_keys
from ramp_env.options import check_options, option
from ramp_env.units import SECONDS_PER_HOUR, VEHICLE_LENGTH_KM

ORIGIN = "origin"
BUILTIN_SCENARIOS = ("nominal", "lane-drop", "lane-drop-all", "incident", "rain", "snow", "calendar", "roadworks",
                     "hegyi2005", "corridor")
#: The built-in scenarios shipped as their own file (on the network that file names).
_SCENARIO_FILES = {"hegyi2005": "hegyi2005_scenario.toml", "corridor": "corridor_scenario.toml"}


@dataclass(frozen=True)
class DemandProfile:
    """Piecewise-linear demand profiles (veh/h) at ``times_h`` (h of day), held constant outside."""

    times_h: tuple[float, ...]
    flows_vehph: Mapping[str, tuple[float, ...]]

    def __post_init__(self) -> None:
        t = np.asarray(self.times_h, dtype=float)
        if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise ValueError("demand.times_h must be a non-empty strictly increasing list of hours")
        if ORIGIN not in self.flows_vehph:
            raise ValueError(f"demand: a profile named {ORIGIN!r} (mainline) is required")
        for k, v in self.flows_vehph.items():
            a = np.asarray(v, dtype=float)
            if a.shape != t.shape:
                raise ValueError(f"demand.{k}: {a.size} values for {t.size} times")
            if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 20000):
                raise ValueError(f"demand.{k}: flows must be in [0, 20000] veh/h")

    def at(self, times_h: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """Demand (veh/h) of the streams ``names`` at ``times_h``: shape (len(times_h), len(names))."""
        return np.stack([np.interp(times_h, self.times_h, self.flows_vehph[n]) for n in names], axis=-1)


#: Where a day's per-cycle demand noise comes from: the day's generator (a plan for the day knows
#: it), or the luck of each draw (a plan for the day knows only the scale, the shift and the profile).
NOISE_SOURCES = ("day", "luck")


@dataclass(frozen=True)
class DemandVariation:
    """Day-to-day demand variation (see the module docstring for the meaning of each field)."""

    scale_sd: float = 0.05
    shift_sd_min: float = 10.0
    noise_sd: float = 0.05
    noise_corr: float = 0.8
    noise_source: str = field(default="day", metadata={"omit_at_default": True})

    def __post_init__(self) -> None:
        for name, high in (("scale_sd", 0.5), ("shift_sd_min", 120.0), ("noise_sd", 0.5)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= high):
                raise ValueError(f"variation.{name} must be in [0, {high}], got {v!r}")
        if not (isinstance(self.noise_corr, (int, float)) and 0.0 <= self.noise_corr < 1.0):
            raise ValueError(f"variation.noise_corr must be in [0, 1), got {self.noise_corr!r}")
        if self.noise_source not in NOISE_SOURCES:
            raise ValueError(f"variation.noise_source must be one of {list(NOISE_SOURCES)}, got {self.noise_source!r}")


@dataclass(frozen=True)
class LaneChange:
    """``segment`` runs with ``lanes`` lanes from ``start_h`` to ``end_h`` (None: horizon bounds).

    Vehicles are kept: the density stays, rho_max and capacity scale with the lanes in use.
    """

    segment: str
    lanes: int
    start_h: float | None = None
    end_h: float | None = None


@dataclass(frozen=True)
class InitialState:
    """The state at the start of the episode, per cell: density (veh/km/lane) and, optionally,
    METANET's speed (km/h); e.g. the published initial state of a benchmark."""

    density_vehpkmpl: tuple[float, ...]
    speed_kmh: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        rho = np.asarray(self.density_vehpkmpl, dtype=float)
        rho_max = 1.0 / VEHICLE_LENGTH_KM
        if rho.ndim != 1 or rho.size < 1 or not np.all(np.isfinite(rho)) or np.any(rho < 0) or np.any(rho > rho_max):
            raise ValueError(f"initial_state.density_vehpkmpl must be a non-empty list of densities in [0, {rho_max:.1f}] veh/km/lane")
        object.__setattr__(self, "density_vehpkmpl", tuple(float(x) for x in rho))
        if self.speed_kmh is not None:
            v = np.asarray(self.speed_kmh, dtype=float)
            if v.shape != rho.shape or not np.all(np.isfinite(v)) or np.any(v < 0) or np.any(v > 300):
                raise ValueError(f"initial_state.speed_kmh must hold {rho.size} speeds (one per cell) in [0, 300] km/h")
            object.__setattr__(self, "speed_kmh", tuple(float(x) for x in v))


@dataclass(frozen=True)
class Scenario:
    """A demand scenario on a network: horizon, demand (times ``demand_scale``), variation, lane
    changes, optionally the initial state (default: the free-flow equilibrium of the demand) and an
    incident model (:class:`~ramp_env.road.incidents.IncidentModel`: one random incident a day) and a
    weather model (:class:`~ramp_env.road.weather.WeatherModel`: a forecast morning rain spell a day) and a
    calendar (:class:`~ramp_env.road.day_types.CalendarModel`: the day's type, known in the morning) and
    roadworks (:class:`~ramp_env.road.roadworks.RoadworksModel`: an overnight lane closure, its pick-up
    time published)."""

    name: str
    start_h: float
    end_h: float
    demand: DemandProfile
    variation: DemandVariation = field(default_factory=DemandVariation)
    lane_changes: tuple[LaneChange, ...] = ()
    demand_scale: float = option(1.0, doc="every demand profile multiplied by this factor", unit="× (factor)",
                                 low=0.0, low_open=True, high=3.0)
    network: str | None = None
    initial_state: InitialState | None = None
    incidents: IncidentModel | None = None
    #: added after references shipped: a scenario without weather is the one it was (fingerprints omit it)
    weather: WeatherModel | None = field(default=None, metadata={"omit_at_default": True})
    calendar: CalendarModel | None = field(default=None, metadata={"omit_at_default": True})
    roadworks: RoadworksModel | None = field(default=None, metadata={"omit_at_default": True})

    def __post_init__(self) -> None:
        if not (0.0 <= self.start_h < self.end_h <= 48.0):
            raise ValueError(f"scenario {self.name!r}: need 0 <= start_h < end_h <= 48, got {self.start_h}, {self.end_h}")
        check_options(self, prefix=f"scenario {self.name!r}: ")
        object.__setattr__(self, "lane_changes", tuple(self.lane_changes))

    def n_cycles(self, cycle_s: float) -> int:
        """Number of whole signal cycles in the horizon."""
        return int(math.floor((self.end_h - self.start_h) * SECONDS_PER_HOUR / cycle_s + 1e-9))

    def cycle_start_h(self, cycle_s: float) -> np.ndarray:
        """Time of day (h) at the start of each cycle."""
        return self.start_h + np.arange(self.n_cycles(cycle_s)) * cycle_s / SECONDS_PER_HOUR

    def cycle_mid_h(self, cycle_s: float) -> np.ndarray:
        """Time of day (h) at the middle of each cycle (where the demand profile is read)."""
        return self.cycle_start_h(cycle_s) + cycle_s / (2.0 * SECONDS_PER_HOUR)

    def check(self, network: Network) -> None:
        """Raise ValueError if the scenario does not fit ``network``."""
        missing = sorted(set(network.ramp_names) - set(self.demand.flows_vehph))
        if missing:
            raise ValueError(f"scenario {self.name!r}: no demand profile for on-ramp(s) {missing}")
        extra = sorted(set(self.demand.flows_vehph) - set(network.ramp_names) - {ORIGIN})
        if extra:
            raise ValueError(f"scenario {self.name!r}: demand for unknown stream(s) {extra}; valid: {[ORIGIN, *network.ramp_names]}")
        for i, lc in enumerate(self.lane_changes):
            network.segment_index(lc.segment)
            if not (isinstance(lc.lanes, int) and lc.lanes >= 1):
                raise ValueError(f"lane_changes[{i}].lanes must be an integer >= 1, got {lc.lanes!r}")
        if self.incidents is not None:
            self.incidents.check(network, self.start_h, self.end_h)
        if self.weather is not None:
            self.weather.check(self.start_h, self.end_h)
        if self.calendar is not None:
            self.calendar.check((ORIGIN, *network.ramp_names), self.start_h, self.end_h)
        if self.roadworks is not None:
            self.roadworks.check(network, self.start_h, self.end_h)
        if self.initial_state is not None and len(self.initial_state.density_vehpkmpl) != network.n_cells:
            raise ValueError(f"scenario {self.name!r}: initial_state.density_vehpkmpl has {len(self.initial_state.density_vehpkmpl)} "
                             f"values; the network has {network.n_cells} cells")

    def demand_days(self, network: Network, cycle_s: float, rngs, noise=None) -> np.ndarray:
        """Demand (veh/h) per cycle, shape (len(rngs), n_cycles, 1 + ramps), columns [origin, ramps...].

        Each entry of ``rngs`` is a ``numpy.random.Generator`` (one drawn day: one call drawing the
        scale, the peak shift and the AR(1) innovations, in that order) or None (the nominal profile).
        ``noise``: optional generators, one per entry (None: that day's own), that draw the AR(1)
        innovations in place of the day's (which are still drawn, so the day's generator moves on
        as without them).
        """
        names = (ORIGIN, *network.ramp_names)
        t_mid = self.cycle_mid_h(cycle_s)
        n, n_t, n_s = len(rngs), t_mid.size, len(names)
        v = self.variation
        z = np.zeros((n, 2 + n_t * n_s))
        drawn = np.zeros(n, dtype=np.bool_)
        for j, rng in enumerate(rngs):
            if rng is not None:
                rng.standard_normal(out=z[j])
                drawn[j] = True
                if noise is not None and noise[j] is not None:
                    noise[j].standard_normal(out=z[j, 2:])
        knots = np.array([self.demand.flows_vehph[name] for name in names], dtype=float)
        out = np.empty((n, n_t, n_s))
        _demand_days(np.asarray(self.demand.times_h, dtype=float), knots, t_mid, z, drawn, v.scale_sd, v.shift_sd_min / 60.0,
                     v.noise_sd, v.noise_corr, self.demand_scale, out)
        return out

    def lanes_schedule(self, network: Network, cycle_s: float, *events: Incident | Rain | None) -> np.ndarray:
        """Lanes in use per cycle and cell, shape (n_cycles, n_cells), with the day's ``events`` (None:
        none) applied in order: an incident or a lane closure (:mod:`ramp_env.road.incidents`,
        :mod:`ramp_env.road.roadworks`) scales its segment's lanes by its share of capacity while it is on
        (fractional effective lanes), a rain spell every cell's while it falls (:mod:`ramp_env.road.weather`)."""
        t0 = self.cycle_start_h(cycle_s)
        lanes = np.tile(network.cell_lanes, (t0.size, 1))
        for lc in self.lane_changes:
            g = network.segment_index(lc.segment)
            start = self.start_h if lc.start_h is None else lc.start_h
            end = self.end_h if lc.end_h is None else lc.end_h
            active = (t0 >= start - 1e-9) & (t0 < end - 1e-9)
            lanes[np.ix_(active, network.cell_segment == g)] = lc.lanes
        for event in events:
            if event is not None:
                lanes = event.apply(lanes, t0, network)
        return lanes

    def with_overrides(self, **changes: Any) -> "Scenario":
        """A copy with fields replaced (``variation`` may be a dict of its fields)."""
        unknown = sorted(set(changes) - set(Scenario.__dataclass_fields__))
        if unknown:
            raise ValueError(f"scenario override: unknown field(s) {unknown}; valid: {sorted(Scenario.__dataclass_fields__)}")
        if isinstance(changes.get("variation"), Mapping):
            changes["variation"] = replace(self.variation, **changes["variation"])
        if "lane_changes" in changes:
            changes["lane_changes"] = tuple(lc if isinstance(lc, LaneChange) else LaneChange(**lc) for lc in changes["lane_changes"])
        if isinstance(changes.get("initial_state"), Mapping):
            changes["initial_state"] = InitialState(**changes["initial_state"])
        if isinstance(changes.get("incidents"), Mapping):
            changes["incidents"] = incident_model_from_dict(changes["incidents"])
        if isinstance(changes.get("weather"), Mapping):
            changes["weather"] = weather_model_from_dict(changes["weather"])
        if isinstance(changes.get("calendar"), Mapping):
            changes["calendar"] = calendar_model_from_dict(changes["calendar"])
        if isinstance(changes.get("roadworks"), Mapping):
            changes["roadworks"] = roadworks_model_from_dict(changes["roadworks"])
        return replace(self, **changes)


@njit(cache=True)
def _demand_days(times_h, knots, t_mid, z, drawn, scale_sd, shift_sd_h, noise_sd, corr, demand_scale, out):  # pragma: no cover
    """Demand days from the standard normals ``z`` (n, 2 + cycles x streams) of each drawn day: the
    day's scale (z[0]), peak shift (z[1]) and a stationary unit-variance AR(1) noise per stream,
    x_0 = e_0, x_k = c x_(k-1) + sqrt(1 - c^2) e_k; undrawn days are the nominal profile. The
    profile is linear between knots (``times_h``) and held constant outside them."""
    n, n_t, n_s = out.shape
    root = np.sqrt(1.0 - corr * corr)
    last = times_h.size - 1
    x = np.zeros(n_s)
    for j in range(n):
        scale = max(0.0, 1.0 + scale_sd * z[j, 0]) if drawn[j] else 1.0
        shift = shift_sd_h * z[j, 1] if drawn[j] else 0.0
        m = 0  # knot interval of the current time (times increase)
        for k in range(n_t):
            t = t_mid[k] - shift
            while m < last and times_h[m + 1] <= t:
                m += 1
            for c in range(n_s):
                e = z[j, 2 + k * n_s + c]
                x[c] = e if k == 0 else corr * x[c] + root * e
                if t <= times_h[0]:
                    base = knots[c, 0]
                elif m >= last:
                    base = knots[c, last]
                else:
                    base = (knots[c, m + 1] - knots[c, m]) / (times_h[m + 1] - times_h[m]) * (t - times_h[m]) + knots[c, m]
                d = demand_scale * base * scale * (1.0 + noise_sd * x[c])
                out[j, k, c] = d if d > 0.0 else 0.0


def scenario_from_dict(data: Mapping[str, Any], base_dir: Path | None = None) -> Scenario:
    """Build and validate a scenario from a parsed TOML document."""
    no_unknown_keys("scenario", data, {"name", "network", "start_h", "end_h", "demand_scale", "demand", "variation",
                                        "lane_changes", "initial_state", "incidents", "weather", "calendar",
                                        "roadworks"})
    for key in ("name", "start_h", "end_h", "demand"):
        if key not in data:
            raise ValueError(f"scenario.{key} is required")
    dem = dict(data["demand"])
    if "csv" in dem:
        dem = _demand_csv((base_dir or Path(".")) / dem["csv"])
    if "times_h" not in dem:
        raise ValueError("demand.times_h is required (or demand.csv)")
    times = tuple(float(t) for t in dem.pop("times_h"))
    profile = DemandProfile(times, {k: tuple(float(x) for x in v) for k, v in dem.items()})
    var_keys = set(DemandVariation.__dataclass_fields__)
    no_unknown_keys("variation", data.get("variation", {}), var_keys)
    variation = DemandVariation(**data.get("variation", {}))
    lcs = []
    for i, lc in enumerate(data.get("lane_changes", [])):
        no_unknown_keys(f"lane_changes[{i}]", lc, set(LaneChange.__dataclass_fields__))
        lcs.append(LaneChange(**lc))
    network = str((base_dir or Path(".")) / data["network"]) if "network" in data else None
    initial = None
    if "initial_state" in data:
        no_unknown_keys("initial_state", data["initial_state"], set(InitialState.__dataclass_fields__))
        if "density_vehpkmpl" not in data["initial_state"]:
            raise ValueError("initial_state.density_vehpkmpl is required")
        initial = InitialState(**data["initial_state"])
    incidents = incident_model_from_dict(data["incidents"]) if "incidents" in data else None
    weather = weather_model_from_dict(data["weather"]) if "weather" in data else None
    calendar = calendar_model_from_dict(data["calendar"]) if "calendar" in data else None
    roadworks = roadworks_model_from_dict(data["roadworks"]) if "roadworks" in data else None
    return Scenario(data["name"], float(data["start_h"]), float(data["end_h"]), profile, variation, tuple(lcs),
                    float(data.get("demand_scale", 1.0)), network, initial, incidents, weather, calendar, roadworks)


def _demand_csv(path: Path) -> dict[str, list[float]]:
    if not path.is_file():
        raise ValueError(f"demand csv not found: {path}")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "time_h" not in rows[0]:
        raise ValueError(f"{path}: a demand CSV needs a header with time_h, origin and one column per ramp")
    cols = {k: [float(r[k]) for r in rows] for k in rows[0]}
    cols["times_h"] = cols.pop("time_h")
    return cols


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name or a scenario TOML file.

    ``nominal``: the default morning peak (``data/scenario_nominal.toml``, sized by the rule in
    that file). ``lane-drop``: the same day with an incident, the paper's sudden change, S2 at
    2 lanes instead of 3 from 07:30 to 08:30; ``lane-drop-all``: S2 at 2 lanes all morning (the
    paper's setting). ``incident``: the nominal day with one random incident a day
    (``data/scenario_incident.toml``: the incident model and its sizing rule). ``rain``: the nominal
    day with a forecast morning rain spell (``data/scenario_rain.toml``: the weather model and its
    sizing rule, :mod:`ramp_env.road.weather` for the sources); ``snow``: the same with a morning snowfall
    (``data/scenario_snow.toml``). ``calendar``: the nominal day as a
    workday, a holiday or a day with a planned event, known in the morning
    (``data/scenario_calendar.toml``). ``roadworks``: the nominal day with an overnight lane closure
    whose published pick-up runs into the morning (``data/scenario_roadworks.toml``,
    :mod:`ramp_env.road.roadworks` for the sources). ``hegyi2005``: the
    METANET benchmark of Hegyi et al. (2005) on its own network (``data/hegyi2005_*.toml``).
    ``corridor``: a generated 32 km motorway with 10 metered on-ramps and 9 off-ramps, its demand
    sized merge by merge by nominal's rule (``data/corridor_*.toml``, written by
    ``scripts/make_corridor.py``). ``python scripts/size_scenarios.py`` prints the demand/capacity
    arithmetic.
    """
    if str(name_or_path) in _SCENARIO_FILES:
        data = resources.files("ramp_env.data")
        text = data.joinpath(_SCENARIO_FILES[str(name_or_path)]).read_text()
        return scenario_from_dict(tomllib.loads(text), Path(str(data)))
    if str(name_or_path) in BUILTIN_SCENARIOS:
        text = resources.files("ramp_env.data").joinpath("scenario_nominal.toml").read_text()
        nominal = scenario_from_dict(tomllib.loads(text))
        if name_or_path == "lane-drop":
            return nominal.with_overrides(name="lane-drop", lane_changes=(LaneChange("S2", 2, 7.5, 8.5),))
        if name_or_path == "lane-drop-all":
            return nominal.with_overrides(name="lane-drop-all", lane_changes=(LaneChange("S2", 2),))
        if name_or_path == "incident":
            table = tomllib.loads(resources.files("ramp_env.data").joinpath("scenario_incident.toml").read_text())
            no_unknown_keys("scenario_incident.toml", table, {"name", "incidents"})
            return nominal.with_overrides(name=table["name"], incidents=incident_model_from_dict(table["incidents"]))
        if name_or_path in ("rain", "snow"):
            file = f"scenario_{name_or_path}.toml"
            table = tomllib.loads(resources.files("ramp_env.data").joinpath(file).read_text())
            no_unknown_keys(file, table, {"name", "weather"})
            return nominal.with_overrides(name=table["name"], weather=weather_model_from_dict(table["weather"]))
        if name_or_path == "calendar":
            table = tomllib.loads(resources.files("ramp_env.data").joinpath("scenario_calendar.toml").read_text())
            no_unknown_keys("scenario_calendar.toml", table, {"name", "calendar"})
            return nominal.with_overrides(name=table["name"], calendar=calendar_model_from_dict(table["calendar"]))
        if name_or_path == "roadworks":
            table = tomllib.loads(resources.files("ramp_env.data").joinpath("scenario_roadworks.toml").read_text())
            no_unknown_keys("scenario_roadworks.toml", table, {"name", "roadworks"})
            return nominal.with_overrides(name=table["name"], roadworks=roadworks_model_from_dict(table["roadworks"]))
        return nominal
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.parent != Path("."):
        if not path.is_file():
            raise ValueError(f"scenario file not found: {path}")
    elif not path.is_file():
        raise ValueError(f"unknown scenario {str(name_or_path)!r}: valid names are {list(BUILTIN_SCENARIOS)}, or a TOML file path")
    with open(path, "rb") as fh:
        return scenario_from_dict(tomllib.load(fh), base_dir=path.parent)
