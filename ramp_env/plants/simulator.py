"""The batched simulator: ``n`` scenarios of one network and one plant stepping together, one
signal cycle a step.

:class:`SimConfig` names the plant (:data:`ramp_env.plants.PLANTS`), its parameters, the signals
(:class:`ramp_env.road.signals.SignalConfig`), the internal step and the queue override;
:class:`Simulator` holds the state every plant shares (:data:`ramp_env.plants.base.STATE`), the
demand days, lane schedules and breakdown flows, the cycle outputs and the KPI sums, and runs the
plant's compiled kernels over them. The physics are the plants' (:mod:`ramp_env.plants.ctm`,
:mod:`ramp_env.plants.metanet`).

Summation convention: the TTS, TTD and detector averages of a cycle use the state at the start
of each internal step (a left Riemann sum, k = 0 .. K-1 over the episode).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numba import get_num_threads, njit

from ramp_env.bundle import bundle
from ramp_env.road.diagrams import GRID_PCT, GRID_STEP_PCT
from ramp_env.plants.kpis import EpisodeKPIs
from ramp_env.road.network import Network
from ramp_env.options import check_options, documented, option
from ramp_env.plants import PLANTS, plant_class
from ramp_env.plants.base import STATE, CycleOutput, Inputs, KernelArgs, State
from ramp_env.road.signals import SIGNAL, SignalConfig
from ramp_env.units import SECONDS_PER_HOUR, VEHICLE_LENGTH_KM, occupancy_pct


@documented
@dataclass(frozen=True)
class SimConfig:
    """Simulation parameters: the plant, its parameters dataclass (``params``: ``CtmParams``,
    ``MetanetParams``; None: its defaults), the signals (``signal``,
    :class:`~ramp_env.road.signals.SignalConfig`), the internal step, the queue override and dark signals.

    ``dt_s`` = 8 s (5 internal steps per 40 s cycle) is inside the CFL limit of the paper's
    network at 0.5 km cells; episode TTS differs by < 0.1 % from dt_s = 1 s there.
    """

    plant: str = option("ctm", choices=PLANTS, allowed="the names of `ramp_env.plants.PLANTS`",
                        doc="the simulator: Godunov LWR with stochastic breakdown, or second-order METANET")
    params: Any = None
    signal: SignalConfig = SIGNAL
    dt_s: float = option(8.0, doc="internal simulation step", unit="s", low=0.1, high=60.0,
                         allowed="a whole divisor of the signal cycle, within the network's CFL limit")
    override_fraction: float | None = option(0.8, doc="the queue at which the green goes to the full cycle (None: no override)",
                                             unit="fraction of storage", low=0.0, low_open=True, high=1.0, optional=True)
    metering: bool = option(True, choices=(True, False), doc="False: dark signals")

    def __post_init__(self) -> None:
        check_options(self)
        cls = plant_class(self.plant)
        if self.params is None:
            object.__setattr__(self, "params", cls.Params())
        elif not isinstance(self.params, cls.Params):
            raise ValueError(f"params: the {self.plant!r} plant takes {cls.Params.__name__}, got {type(self.params).__name__}")
        if not isinstance(self.signal, SignalConfig):
            raise ValueError(f"signal must be a SignalConfig, got {type(self.signal).__name__}")
        n_sub = self.signal.cycle_s / self.dt_s
        if abs(n_sub - round(n_sub)) > 1e-9:
            raise ValueError(f"dt_s must divide cycle_s into whole substeps, got {self.dt_s} for a {self.signal.cycle_s} s cycle")
        cls.check(self)

    @property
    def cycle_s(self) -> float:
        """The signal cycle (s)."""
        return self.signal.cycle_s

    @property
    def substeps(self) -> int:
        """Internal steps per cycle."""
        return int(round(self.signal.cycle_s / self.dt_s))

    def check(self, network: Network) -> None:
        """CFL: dt <= min cell length / fastest wave speed; raise ValueError naming the limit."""
        limit = network.max_stable_dt_s()
        if self.dt_s > limit:
            raise ValueError(f"dt_s = {self.dt_s} s violates the CFL condition on this network: dt_s <= {limit:.2f} s "
                             "(shortest cell length / fastest wave speed of its diagrams)")


#: Batches at least this large use the multi-threaded driver (same per-scenario code, same bits).
PARALLEL_MIN_BATCH = 32


@njit(cache=True, nogil=True, error_model="numpy")
def _free_flow_flows(demand, lanes, ramp_at, split, capacity):  # pragma: no cover - compiled by numba
    """Per-lane flows (capped at capacity) and inflows (veh/h) of the free-flow equilibrium carrying
    ``demand`` (n, [origin, ramps...]) down the cells: q_c = q_(c-1) (1 - beta_c) + ramp demand."""
    n, nc = lanes.shape
    q_lane, q_in = np.empty((n, nc)), np.empty((n, nc))
    for s in range(n):
        q = demand[s, 0]
        for c in range(nc):
            r = ramp_at[c]
            q = q * (1.0 - split[c]) + (demand[s, 1 + r] if r >= 0 else 0.0)
            q_lane[s, c] = min(q / lanes[s, c], capacity[c])
            q_in[s, c] = q_lane[s, c] * lanes[s, c]
    return q_lane, q_in


class Simulator:
    """``n`` independent scenarios of one network stepping together, one signal cycle per step.

    State (arrays over scenarios, :data:`~ramp_env.plants.base.STATE`): ``rho`` (n, cells) veh/km,
    ``queue`` (n, ramps) veh, ``origin_queue`` (n,) veh, ``counters`` (n, 2) cumulative [entered,
    exited] veh, ``k`` (n,) cycle index, CTM's ``broken`` (n, cells) bottleneck flags and
    ``inflow_hist`` (n, cells, window) the last cycles' inflows (veh/h), METANET's ``speed`` (n,
    cells) km/h; ``kpis`` (:class:`ramp_env.plants.kpis.EpisodeKPIs`) sums the episode KPIs. The demand day,
    lane schedule (with the day's incident, if the scenario has an incident model) and breakdown
    flows (``breakdown_fraction``, (n, cells), fractions of capacity) of each scenario are set by
    :meth:`reset`; ``incidents`` (n,) holds each day's :class:`~ramp_env.road.incidents.Incident` (or
    None; a record only: the physics is in ``lanes_schedules``, which :meth:`snapshot` carries);
    with a weather model, ``forecasts`` and ``rains`` (n,) hold each day's
    :class:`~ramp_env.road.weather.RainForecast` and :class:`~ramp_env.road.weather.Rain` (records: the rain's
    physics is in ``lanes_schedules`` and ``weather_speed_factor`` (n, cycles), the share of the
    free-flow speed drivers keep to, both carried by :meth:`snapshot`; a scenario override keeps the
    scenario's weather model or its absence); with a calendar, ``calendar_days`` (n,) holds each
    day's :class:`~ramp_env.road.day_types.CalendarDay` (a record: its demand is in ``demand_days``); with
    roadworks, ``closure_plans`` and ``closures`` (n,) hold each day's published and actual
    :class:`~ramp_env.road.roadworks.PlannedClosure` and :class:`~ramp_env.road.roadworks.Closure` (records:
    the physics is in ``lanes_schedules``).
    ``plant``: the :class:`~ramp_env.plants.base.Plant`.
    """

    def __init__(self, network: Network, scenario, config: SimConfig = SimConfig(), n: int = 1):
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        config.check(network)
        scenario.check(network)
        self.network, self.scenario, self.config, self.n = network, scenario, config, int(n)
        self.n_cycles = scenario.n_cycles(config.cycle_s)
        if self.n_cycles < 1:
            raise ValueError(f"scenario {scenario.name!r} is shorter than one {config.cycle_s:g} s cycle")
        self.plant = plant = plant_class(config.plant)(network, config)
        nc, nr, ns = network.n_cells, len(network.onramps), len(network.segments)
        diagrams = network.diagrams
        self._segment_cells = [np.flatnonzero(network.cell_segment == g) for g in range(ns)]
        # the free branch of each segment's diagram (occupancy % as a function of demand per lane)
        self._cell_capacity = np.array([d.capacity_vehph_per_lane for d in diagrams])[network.cell_segment]
        crit_index = [int(round(d.critical_occupancy_pct / GRID_STEP_PCT)) for d in diagrams]
        self._free_branches = [(d.demand_vehph_per_lane[: k + 1], GRID_PCT[: k + 1]) for d, k in zip(diagrams, crit_index)]
        self.rho = np.zeros((self.n, nc))
        self.queue = np.zeros((self.n, nr))
        self.origin_queue = np.zeros(self.n)
        self.counters = np.zeros((self.n, 2))
        self.k = np.zeros(self.n, dtype=np.int64)
        self.broken = np.zeros((self.n, nc), dtype=np.bool_)
        self.inflow_hist = np.zeros((self.n, nc, plant.window_cycles))
        self.speed = np.zeros((self.n, nc))
        self.initial_vehicles = np.zeros(self.n)
        # (n, cycles, ...) views of cycle-major arrays: a cycle's rows of all scenarios lie together, where
        # scenario-major ones put each scenario's row of a cycle on a page of its own (a TLB miss each)
        self.demand_days = np.zeros((self.n_cycles, self.n, 1 + nr)).transpose(1, 0, 2)
        self.breakdown_fraction = np.stack([plant.breakdown_fractions(None, nc)] * self.n)
        base_lanes = scenario.lanes_schedule(network, config.cycle_s)
        self.lanes_schedules = np.broadcast_to(base_lanes[:, None], (self.n_cycles, self.n, nc)).copy().transpose(1, 0, 2)
        self.incidents: list = [None] * self.n
        self.forecasts: list = [None] * self.n
        self.calendar_days: list = [None] * self.n
        self.rains: list = [None] * self.n
        self.closure_plans: list = [None] * self.n
        self.closures: list = [None] * self.n
        # the share of the free-flow speed drivers keep to per slot and cycle (the rain's; 1 when dry)
        self.weather_speed_factor = np.ones((self.n, self.n_cycles))
        self._cell_free_speed = np.array([d.free_speed_kmh for d in diagrams])[network.cell_segment]
        # a slot may be rained on: the speed input is set every step, and snapshots carry the speed factors
        self._weather = scenario.weather is not None
        self.out = CycleOutput.empty(self.n, ns, nc, nr)
        self.kpis = EpisodeKPIs(self.n, nr)
        self._rows = np.arange(self.n)
        self._cycle_h = config.cycle_s / SECONDS_PER_HOUR
        sig = config.signal
        signal = (bool(config.metering), float(sig.cycle_s), config.substeps, float(sig.green_min_s), float(sig.green_max_s))
        self._outs = self.out.arrays()
        self._kpi = self.kpis.kernel_arrays()
        self._green = np.zeros((self.n, nr))  # the greens of the cycle being stepped (s)
        self.speed_limit = np.full((self.n, nc), np.inf)  # drivers' speed limit of the cycle per cell (km/h)
        self._gantry_cells = network.gantry_cells
        self._alpha = network.vsl.alpha if network.vsl is not None else 0.0
        self._active = np.ones(self.n, dtype=np.bool_)
        self._limited = False  # speed_limit holds a limit somewhere (else all +inf)
        self._all_active = True  # _active is all True
        # the kernel's one argument (:mod:`ramp_env.bundle`) over the arrays, all updated in place
        self._args = bundle(KernelArgs(State(*(getattr(self, name) for name in STATE)),
                                       Inputs(self.demand_days, self._green, self.lanes_schedules, self.breakdown_fraction,
                                              self.speed_limit),
                                       plant.static(), plant.constants(signal), self._outs, self._kpi, self._active))
        self._n_chunks = min(self.n, 4 * get_num_threads())

    # ------------------------------------------------------------------ episodes
    def reset(self, rngs, indices=None, scenarios=None, luck=None, noise=None) -> None:
        """Start new episodes in scenario slots ``indices`` (default all).

        ``rngs``: one ``numpy.random.Generator`` (or None: the nominal day, median breakdown flows,
        no incident, no rain, no day type) per index; each draws the demand day, then (only if the
        scenario has a calendar) the day's type, then (with a weather model) the day's rain forecast,
        then (with roadworks) the day's published lane closure, then the breakdown flows, then (with
        an incident model) the day's incident, then (with a weather model) the rain that falls, then
        (with roadworks) the closure's overrun.
        ``scenarios``: optional per-index scenario overrides (same horizon and network).
        ``luck``: optional generators (one per index) that draw the breakdown flows, the incident, the
        rain that falls and the overrun instead of ``rngs`` (the demand, the forecast and the published
        closure stay ``rngs``').
        ``noise``: optional generators (one per index, or None for the day's own) that draw the
        demand's per-cycle noise (:meth:`Scenario.demand_days`); the day's scale and shift stay ``rngs``'.
        """
        idx = self._rows if indices is None else np.asarray(indices, dtype=np.int64)
        if len(rngs) != len(idx):
            raise ValueError(f"reset: {len(rngs)} generators for {len(idx)} scenarios")
        cyc = self.config.cycle_s
        scens = [self.scenario if scenarios is None or sc is None else sc for sc in (scenarios or [None] * len(idx))]
        for j, i in enumerate(idx):
            scen = scens[j]
            if scen is not self.scenario:
                scen.check(self.network)
                if scen.n_cycles(cyc) != self.n_cycles:
                    raise ValueError(f"scenario override must keep the horizon ({self.n_cycles} cycles), got {scen.n_cycles(cyc)}")
                for name, here, there in (("weather model", self.scenario.weather, scen.weather),
                                          ("roadworks", self.scenario.roadworks, scen.roadworks)):
                    if (here is None) != (there is None):  # the task's readings are built for the scenario's
                        raise ValueError(f"scenario override must keep the scenario's {name} or its absence: "
                                         f"{self.scenario.name!r} has {'none' if here is None else 'one'}")
                if self._weather and scen.weather.precipitation != self.scenario.weather.precipitation:
                    raise ValueError(f"scenario override must keep the weather's precipitation "
                                     f"({self.scenario.weather.precipitation!r}), got {scen.weather.precipitation!r}")
            if scen is not self.scenario or scenarios is not None:
                self.lanes_schedules[i] = scen.lanes_schedule(self.network, cyc)
        if all(sc is self.scenario for sc in scens):
            self.demand_days[idx] = self.scenario.demand_days(self.network, cyc, rngs, noise)
        else:
            for j, i in enumerate(idx):
                self.demand_days[i] = scens[j].demand_days(self.network, cyc, [rngs[j]], None if noise is None else [noise[j]])[0]
        streams = ("origin", *self.network.ramp_names)
        t_mid = self.scenario.cycle_mid_h(cyc)
        for j, i in enumerate(idx):  # the calendar and the forecast are the day's: an operator has them in the morning
            calendar, weather = scens[j].calendar, scens[j].weather
            self.calendar_days[i] = None if calendar is None or rngs[j] is None else calendar.draw(rngs[j])
            if self.calendar_days[i] is not None:
                self.demand_days[i] = calendar.apply(self.demand_days[i], self.calendar_days[i], t_mid, streams)
            self.forecasts[i] = None if weather is None or rngs[j] is None else weather.forecast(rngs[j])
            works = scens[j].roadworks
            self.closure_plans[i] = None if works is None or rngs[j] is None else works.plan(rngs[j], self.network, scens[j].start_h)
        nc = self.network.n_cells
        luck = rngs if luck is None else luck
        if len(luck) != len(idx):
            raise ValueError(f"reset: {len(luck)} luck generators for {len(idx)} scenarios")
        self.breakdown_fraction[idx] = np.stack([self.plant.breakdown_fractions(rng, nc) for rng in luck])
        t0 = self.scenario.cycle_start_h(cyc)
        for j, i in enumerate(idx):
            scen = scens[j]
            incidents, weather = scen.incidents, scen.weather
            self.incidents[i] = None if incidents is None or luck[j] is None else incidents.draw(luck[j], self.network)
            self.rains[i] = None if self.forecasts[i] is None else weather.realise(self.forecasts[i], luck[j])
            plan = self.closure_plans[i]
            self.closures[i] = None if plan is None else scen.roadworks.realise(plan, luck[j])
            if incidents is not None or weather is not None or scen.roadworks is not None:  # else it keeps its lanes
                self.lanes_schedules[i] = scen.lanes_schedule(self.network, cyc, self.closures[i], self.incidents[i],
                                                              self.rains[i])
            if self._weather:
                self.weather_speed_factor[i] = 1.0 if self.rains[i] is None else self.rains[i].speed_factors(t0)
        rho, q_in = self.free_flow_state(self.demand_days[idx, 0], self.lanes_schedules[idx, 0])
        self.plant.start_day(self, idx, rho, q_in)
        self.rho[idx] = rho
        for j, i in enumerate(idx):
            if scens[j].initial_state is not None:
                self._set_initial_state(i, scens[j].initial_state)
        self.inflow_hist[idx] = q_in[:, :, None]
        self.broken[idx] = False
        self.queue[idx] = 0.0
        self.origin_queue[idx] = 0.0
        self.counters[idx] = 0.0
        self.k[idx] = 0
        self.kpis.reset(idx)
        self.initial_vehicles[idx] = self.vehicles()[idx]
        self._report_initial(idx, q_in)

    def _set_initial_state(self, i: int, initial) -> None:
        """Scenario slot ``i`` from the scenario's :class:`~ramp_env.road.scenarios.InitialState`: densities
        (veh/km/lane, times the lanes in use) and the plant's own state (METANET: speeds)."""
        lanes = self.lanes_schedules[i, 0]
        rho_l = np.asarray(initial.density_vehpkmpl, dtype=float)
        self.rho[i] = rho_l * lanes
        self.plant.set_initial_state(self, i, initial, rho_l)

    def _report_initial(self, idx: np.ndarray, q_in: np.ndarray) -> None:
        """Detector rows of ``out`` for a fresh episode: the initial (equilibrium) state read through
        the detectors, so that the first observation has measurements before any cycle ran."""
        net, o = self.network, self.out
        o.cell_occupancy_pct[idx] = occupancy_pct(self.rho[idx], self.lanes_schedules[idx, 0])
        o.window_inflow_vehph[idx] = q_in
        cell_occ = o.cell_occupancy_pct[idx]
        for g, (seg, cells) in enumerate(zip(net.segments, self._segment_cells)):
            occ = cell_occ[:, cells] @ net.detector_weights[cells]
            o.occupancy_pct[idx, g] = occ
            o.speed_kmh[idx, g] = seg.diagram.speed(occ)
            o.flow_vehph[idx, g] = seg.lanes * seg.diagram.flow(occ)
        o.queue_veh[idx] = self.queue[idx]
        o.origin_queue_veh[idx] = self.origin_queue[idx]
        o.ramp_demand_vehph[idx] = self.demand_days[idx, 0, 1:]
        o.ramp_flow_vehph[idx] = self.demand_days[idx, 0, 1:]  # free flow, empty queues: the ramps carry their demand

    def free_flow_state(self, demand_vehph: np.ndarray, lanes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The free-flow equilibrium carrying ``demand_vehph`` (n, [origin, ramps...]): densities
        (veh/km) and inflows (veh/h) per cell.

        Each cell carries the demand entering upstream of it (capped at its capacity), at the
        free-branch density of its diagram; ``lanes`` (n, cells) are the lanes in use.
        """
        net = self.network
        lanes = np.ascontiguousarray(lanes, dtype=float)
        q_lane, q_in = _free_flow_flows(np.ascontiguousarray(demand_vehph, dtype=float), lanes, net.ramp_interface,
                                        net.offramp_split, self._cell_capacity)
        occ = np.empty(lanes.shape)
        for cells, (demand_curve, grid) in zip(self._segment_cells, self._free_branches):  # one inversion per diagram
            occ[:, cells] = np.interp(q_lane[:, cells], demand_curve, grid)
        return occ / 100.0 * lanes / VEHICLE_LENGTH_KM, q_in

    @property
    def done(self) -> np.ndarray:
        """True where the scenario reached the end of its horizon."""
        return self.k >= self.n_cycles

    def vehicles(self) -> np.ndarray:
        """Vehicles now in the system (cells + ramp queues + origin queue), per scenario."""
        return self.rho @ self.network.cell_length_km_array + self.queue.sum(axis=1) + self.origin_queue

    def time_of_day_h(self) -> np.ndarray:
        """Time of day (h) at the start of the next cycle."""
        return self.k * self._cycle_h + self.scenario.start_h

    def bottleneck_cells(self, cycle: int = 0, i: int = 0) -> np.ndarray:
        """Cells that are bottlenecks in ``cycle`` of scenario ``i``: entered by an on-ramp merge (not
        onto an added lane), or with fewer lanes than the cell upstream (a lane drop)."""
        lanes = self.lanes_schedules[i, cycle]
        up = np.concatenate([lanes[:1], lanes[:-1]])
        return np.flatnonzero(((self.network.ramp_interface[:-1] >= 0) & (lanes <= up)) | (lanes < up))

    # ------------------------------------------------------------------ stepping
    def step(self, green_s: np.ndarray, active: np.ndarray | None = None,
             speed_limit_kmh: np.ndarray | None = None) -> CycleOutput:
        """Advance the scenarios (all, or where ``active``) one cycle with greens ``green_s`` (n, ramps) in s.

        ``speed_limit_kmh``: the limit each gantry of the network's ``vsl`` shows in the cycle, (n,
        gantries) km/h (drivers take (1 + alpha) x it, :mod:`ramp_env.plants`); None: no limit.
        The simulator takes them as given (the env's rules, :meth:`ramp_env.road.network.SpeedLimits.admissible`,
        are its callers').

        Greens are clipped to [green_min_s, green_max_s]; a green of a whole cycle (or more) switches
        that ramp's signal dark for the cycle (planners use it; the env's actions never ask for it);
        ignored with ``metering=False``.
        Scenarios at the end of their horizon must be reset first. Rows of the output that
        were not active keep their previous values.
        """
        self._green[...] = green_s
        if self._weather:  # drivers keep below the rain's share of the free-flow speed, a limit or not
            f = self.weather_speed_factor[self._rows, np.minimum(self.k, self.n_cycles - 1)]
            np.multiply(f[:, None], self._cell_free_speed, out=self.speed_limit)
            self.speed_limit[f >= 1.0] = np.inf
            self._limited = True
        if speed_limit_kmh is not None:
            lim = np.asarray(speed_limit_kmh, dtype=float)
            if lim.shape != (self.n, len(self._gantry_cells)) or not np.isfinite(lim).all() or (lim <= 0).any():
                raise ValueError(f"speed_limit_kmh must be finite, > 0, shape {(self.n, len(self._gantry_cells))}; "
                                 f"got shape {lim.shape}")
            for j, cells in enumerate(self._gantry_cells):
                shown = ((1.0 + self._alpha) * lim[:, j])[:, None]
                self.speed_limit[:, cells] = np.minimum(self.speed_limit[:, cells], shown) if self._weather else shown
            self._limited = True
        elif self._limited and not self._weather:
            self.speed_limit.fill(np.inf)
            self._limited = False
        if active is None:
            if not self._all_active:
                self._active.fill(True)
                self._all_active = True
        else:
            self._active[...] = active
            self._all_active = False
        if self.n >= PARALLEL_MIN_BATCH:
            ok = self.plant.kernels[1](self._args, self._n_chunks)
        else:
            ok = self.plant.kernels[0](self._args, 0, self.n)
        if not ok:
            raise RuntimeError("step() on a scenario past its horizon: reset it first")
        return self.out

    # ------------------------------------------------------------------ planners
    @property
    def kernel_args(self):
        """The plant kernels' one argument (:mod:`ramp_env.bundle`) over this simulator's arrays, for
        a caller that runs a kernel itself: ``plant.kernels[0](sim.kernel_args, lo, hi)`` (a benchmark)."""
        return self._args

    def row_arrays(self) -> dict[str, np.ndarray]:
        """Every array with one row per scenario, by name: state, inputs, KPI sums, outputs."""
        inputs = ("initial_vehicles", "demand_days", "lanes_schedules", "breakdown_fraction",
                  *(("weather_speed_factor",) if self._weather else ()))
        arrays = {name: getattr(self, name) for name in (*STATE, *inputs)}
        arrays.update({f"kpis.{f.name}": a for f, a in zip(fields(self.kpis)[2:], self._kpi)})
        arrays.update({f"out.{f.name}": a for f, a in zip(fields(self.out), self._outs)})
        return arrays

    def snapshot(self, i: int) -> dict[str, np.ndarray]:
        """A copy of everything about scenario ``i`` (state, demand day, breakdown flows, KPIs so far),
        by array name: :meth:`restore` continues it, bit for bit, in any slot of a simulator of the
        same network, horizon and configuration. Planners may edit the copy (e.g. ``demand_days``)."""
        return {name: a[i].copy() for name, a in self.row_arrays().items()}

    def restore(self, snapshot: dict[str, np.ndarray], indices=None) -> None:
        """Put a :meth:`snapshot` into slots ``indices`` (default all)."""
        idx = self._rows if indices is None else np.asarray(indices, dtype=np.int64)
        arrays = self.row_arrays()
        if snapshot.keys() != arrays.keys() or any(snapshot[k].shape != a.shape[1:] for k, a in arrays.items()):
            raise ValueError("restore: the snapshot comes from a simulator of another network, horizon or configuration")
        for name, a in arrays.items():
            a[idx] = snapshot[name]

    def episode_kpis(self, i: int = 0) -> dict:
        """Episode KPIs of scenario ``i`` so far (see :mod:`ramp_env.plants.kpis`)."""
        return self.kpis.summary(i, self.network.ramp_names, self.counters[i])
