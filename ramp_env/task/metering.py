"""The metering task shared by every env face: spaces, actions, observations, reward, info (its
options: :mod:`ramp_env.task.config`; its seeds and draws: :mod:`ramp_env.task.draws`).

:class:`MeteringTask` wraps one batched :class:`ramp_env.plants.simulator.Simulator`; the single env
(n = 1), the native Gymnasium vector env and the SB3 VecEnv (n = num_envs) are thin faces over it,
so they produce the same numbers for the same seeds.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from numba import njit

from ramp_env.plants.base import CycleOutput
from ramp_env.plants.kpis import row_of
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import Network
from ramp_env.road.scenarios import Scenario
from ramp_env.task.actions import parse_action
from ramp_env.task.config import EnvConfig
from ramp_env.task.draws import RESET_OPTIONS, check_draws, luck_generator, noise_generator
from ramp_env.task.history import History
from ramp_env.task.info import InfoBlock
from ramp_env.task.measurements import MeasurementBlock
from ramp_env.task.observations import (OBSERVATION_TYPES, READING_ENTRIES, SPEED_LIMIT, ObservationEntry, fault_flags,
                                        stacked_records)
from ramp_env.task.operator_info import readings_for
from ramp_env.task.rendering import space_time_image, text_summary
from ramp_env.task.sensor_faults import DetectorFaults
from ramp_env.task.speed_limit_actions import FORM_OF_KIND, joint_space

#: The action dtypes :func:`_finite_copy` is compiled for; the other numeric ones are converted first.
_COMPILED_DTYPES = frozenset(np.dtype(t) for t in (np.float64, np.float32, np.int64))


@njit(cache=True, nogil=True)
def _finite_copy(a, out):  # pragma: no cover - compiled by numba
    """Copy the 2-D array ``a`` into the float64 array ``out`` (same shape); whether every entry is
    finite (one pass; returning only a bool spares boxing a new array)."""
    finite = True
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[i, j] = a[i, j]
            finite = finite and math.isfinite(out[i, j])
    return finite


class MeteringTask:
    """Actions -> greens -> one simulator cycle -> observations, rewards, infos, for ``n`` scenarios."""

    def __init__(self, config: EnvConfig, n: int, record: bool = False):
        self.config = config
        self.sim = config.build(n)
        self.n = n
        net, cfg = self.sim.network, self.sim.config
        self.n_seg, self.n_ramps = len(net.segments), len(net.onramps)
        self.green_min, self.green_max, self.cycle_s = cfg.signal.green_min_s, cfg.signal.green_max_s, cfg.signal.cycle_s
        # static facts of each ramp's measurement segment (the segment it merges into)
        self.ramp_segment = net.ramp_segment_index
        seg_diagrams = [net.segments[g].diagram for g in self.ramp_segment]
        self.ramp_critical_pct = np.array([d.critical_occupancy_pct for d in seg_diagrams])
        self.ramp_free_speed_kmh = np.array([d.free_speed_kmh for d in seg_diagrams])
        self.ramp_saturation_vehph = np.array([r.saturation_flow_vehph for r in net.onramps])
        self._storage = net.storage_veh
        self._critical_pct = np.array([s.diagram.critical_occupancy_pct for s in net.segments])
        # the last cycle's measurements (detector readings after noise, ramps, queues): what everything reads
        self.measured = MeasurementBlock.empty(n, self.n_seg, self.n_ramps, net.n_cells)
        self.measured.bind(self.sim)
        self._every_row = np.ones(n, dtype=bool)
        self._neg_reward_scale = np.array(-float(config.reward_scale))  # 0-d: numpy 2 multiplies by it ~1 us faster than by a float
        kind, params = parse_action(config.action)
        self.action_type = kind(self, params)
        self.action_space = self.action_type.space()
        # variable speed limits: the gantries' part of the action, the limits shown now (n, gantries) km/h
        self.speed_limits = None
        self.n_gantries = 0
        if config.vsl:
            if net.vsl is None:
                raise ValueError("vsl=True needs a network with a [vsl] table of gantries (ramp_env.road.network)")
            self.speed_limits = net.vsl
            self.n_gantries = len(net.vsl.gantries)
            self.limit_form = FORM_OF_KIND[kind.name](net.vsl)
            self.action_space = joint_space(self.action_space, self.limit_form.space())
            self.limits_kmh = np.full((n, self.n_gantries), net.vsl.high_kmh)
            self._asked_kmh = None
        self._action_shape = (self.n_ramps + self.n_gantries,)
        self._batch_shape = (n, *self._action_shape)
        # detector faults (None when off: no draw, no flag entries)
        self.faults = DetectorFaults(config.sensor_faults, n, self.n_seg, self.cycle_s) if config.sensor_faults else None
        #: per slot: the episode's luck generator (a reset with draw >= 1), else None (the env's generator)
        self.luck: list[np.random.Generator | None] = [None] * n
        # what the operator knows beyond the detectors, per kind the scenario has (ramp_env.task.operator_info):
        # its readings, info keys and observation entries; none without
        scen = self.sim.scenario
        self.readings = readings_for(scen, self.sim.network, n, self.cycle_s)
        self.weather, self.calendar, self.roadworks = (self.readings.get(k) for k in ("weather", "calendar", "roadworks"))
        self.observation_type = OBSERVATION_TYPES[config.observation](self)
        hours = (scen.start_h, scen.end_h - scen.start_h)
        if self.faults is not None:
            self.observation_type = fault_flags(self.observation_type, self.faults)
        for kind, reading in self.readings.items():
            self.observation_type = READING_ENTRIES[kind](self.observation_type, reading, *hours)
        width = self.observation_type.dim + self.n_gantries
        self._rows = np.zeros((n, width), np.float32)  # the observation's dtype: each entry rounded once, when filled
        k = config.history_cycles
        self.history = History(n, k, width) if k > 1 else None
        self.obs_dim = k * width
        self.observation_space = spaces.Box(0.0, 1.0, (self.obs_dim,), np.float32)
        self.started = np.zeros(n, dtype=bool)
        self._ready = False  # every slot has been reset once
        # the same days without metering, for the reward baseline (action-independent)
        self.shadow = None
        if config.reward_baseline == "no-metering":
            self.shadow = Simulator(net, self.sim.scenario, replace(cfg, metering=False), n=n)
            self._dark = np.zeros((n, self.n_ramps))
        self._info = InfoBlock(self.measured)
        # per-cycle history for rendering (only when asked: 38 MB at n = 1024)
        self.record = record
        if record:
            self.history_occupancy = np.zeros((n, self.sim.n_cycles, net.n_cells), np.float32)
            self.history_queue = np.zeros((n, self.sim.n_cycles, self.n_ramps), np.float32)

    @property
    def horizon(self) -> int:
        """Cycles in an episode (the scenario's horizon)."""
        return self.sim.n_cycles

    @property
    def network(self) -> Network:
        """The network the task runs on."""
        return self.sim.network

    @property
    def scenario(self) -> Scenario:
        """The scenario (the episodes' default; a reset option may override it per episode)."""
        return self.sim.scenario

    @property
    def plant_config(self) -> SimConfig:
        """The simulator configuration: the plant, its parameters, the signals, the internal step."""
        return self.sim.config

    @property
    def cycle_index(self) -> np.ndarray:
        """Cycles elapsed (steps taken) in each slot's episode (n,), the simulator's own counter (read only)."""
        return self.sim.k

    @property
    def privileged_outputs(self) -> CycleOutput:
        """The simulator's outputs of the last cycle, before sensor noise (read only): for privileged
        planners (``mpc``); everything else reads :attr:`measured`."""
        return self.sim.out

    @property
    def privileged_rains(self) -> list:
        """Each slot's rain of the day (:class:`ramp_env.road.weather.Rain`, or None), known from the reset
        on (privileged: the observation and info show only the forecast and the rain already fallen)."""
        return list(self.sim.rains)

    @property
    def published_closures(self) -> list:
        """Each slot's published lane closure of the day (:class:`ramp_env.road.roadworks.PlannedClosure`,
        or None), known from the reset on (the permit; what ``info["work_zone_plan"]`` shows)."""
        return list(self.sim.closure_plans)

    @property
    def privileged_incidents(self) -> list:
        """Each slot's incident of the day (:class:`ramp_env.road.incidents.Incident`, or None), known from
        the reset on (privileged: for evaluation and reports; no observation or info entry shows it)."""
        return list(self.sim.incidents)

    def snapshot(self, i: int) -> dict[str, np.ndarray]:
        """A copy of slot ``i``'s simulator state, day and KPIs so far, for planners
        (:meth:`ramp_env.plants.simulator.Simulator.snapshot`; privileged: it holds the whole day)."""
        return self.sim.snapshot(i)

    # ------------------------------------------------------------------ actions
    def greens(self, actions: Any, single: bool = False) -> np.ndarray:
        """Green times (s), shape (n, ramps), from a batch of actions (n, ramps), or with ``single``
        (n = 1, the single-env faces) one action (ramps,); ValueError on bad input.

        NaN/inf, a wrong shape, a non-numeric action or one the action kind rejects raise before
        anything changes (Box actions outside their bounds are clipped; any numeric dtype is
        converted to float64 first, so a value beyond float64's range is an infinite one).
        ``ResetNeeded`` before the first ``reset()``.
        """
        if not self._ready:
            if not self.started.all():
                raise ResetNeeded("call reset() before step()")
            self._ready = True
        a = np.asarray(actions)
        if a.dtype.kind not in "biuf":
            raise ValueError(f"action must be numeric, got {actions!r}")
        shape = self._action_shape if single else self._batch_shape
        if a.shape != shape:
            raise ValueError(f"action has shape {a.shape}; expected {shape}")
        if a.dtype not in _COMPILED_DTYPES:
            with np.errstate(over="ignore"):  # a longdouble beyond float64's range becomes inf, rejected below
                a = a.astype(np.float64)
        copy = np.empty(self._batch_shape)
        if not _finite_copy(a[None] if single else a, copy):
            raise ValueError("action contains NaN or infinite values")
        if self.speed_limits is None:
            return self.action_type.greens(copy)
        asked = self.limit_form.limits_kmh(copy[:, self.n_ramps:])  # validates before anything changes
        greens = self.action_type.greens(np.ascontiguousarray(copy[:, :self.n_ramps]))
        self._asked_kmh = asked
        return greens

    def ask_speed_limits(self, limits_kmh: np.ndarray) -> None:
        """Privileged: the limits (km/h, (n, gantries)) planners ask for in the next :meth:`step`
        (instead of an action's); they pass the same rules (:meth:`ramp_env.road.network.SpeedLimits.admissible`)."""
        if self.speed_limits is None:
            raise ValueError("speed limits need the env option vsl=True")
        lim = np.asarray(limits_kmh, dtype=float)
        if lim.shape != (self.n, self.n_gantries) or not np.isfinite(lim).all():
            raise ValueError(f"limits_kmh must be finite, shape {(self.n, self.n_gantries)}; got shape {lim.shape}")
        self._asked_kmh = lim.copy()

    # ------------------------------------------------------------------ episodes
    def reset(self, idx: np.ndarray, rngs: list[np.random.Generator], options: Mapping[str, Any] | None = None) -> None:
        """New episodes in slots ``idx``; ``rngs[j]`` draws slot ``idx[j]``'s demand day and noise.

        options: ``demand_seed`` (int: draw the day from this seed instead), ``nominal_day``
        (bool), ``scenario`` (a dict of :class:`Scenario` fields to override for this episode),
        ``draw`` (an int >= 0, or one per slot: the day's luck, :func:`luck_generator`; 0, the
        default, draws everything from the day's generator, as ramp-env did before draws existed).
        """
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(RESET_OPTIONS)}")
        draws = check_draws(options.get("draw", 0), len(idx))
        day_rngs: list[np.random.Generator | None] = list(rngs)
        if not self.config.demand_variation or options.get("nominal_day"):
            if any(draws):
                raise ValueError("reset option draw >= 1 needs a drawn day: not with nominal_day or demand_variation=False")
            day_rngs = [None] * len(idx)
        elif options.get("demand_seed") is not None:
            day_rngs = [np.random.default_rng(int(options["demand_seed"])) for _ in idx]
        luck = [rng if d == 0 else luck_generator(rng, d) for rng, d in zip(day_rngs, draws)]
        scenarios = None
        scen = self.sim.scenario
        if options.get("scenario"):
            scen = scen.with_overrides(**dict(options["scenario"]))
            scenarios = [scen] * len(idx)
        noise = None
        if scen.variation.noise_source == "luck":  # a draw >= 1 brings its own minute-scale demand noise
            noise = [noise_generator(rng, d) if d and rng is not None else None for rng, d in zip(day_rngs, draws)]
        self.sim.reset(day_rngs, idx, scenarios, luck, noise)
        for j, i in enumerate(idx):
            self.luck[i] = luck[j] if draws[j] else None
        for reading in self.readings.values():
            reading.reset(idx, self.sim)
        if self.shadow is not None:
            for i in idx:
                self.shadow.restore(self.sim.snapshot(int(i)), [int(i)])
        rows = np.zeros(self.n, dtype=bool)
        rows[idx] = True
        self.measured.read(rows)  # the initial state's readings, without noise
        self.measured.green_s[idx] = self.sim.config.cycle_s if not self.sim.config.metering else self.green_max
        if self.faults is not None:  # after every other reset draw, from generators spawned off the luck's
            self.faults.reset(idx, [rngs[j] if self.luck[i] is None else self.luck[i] for j, i in enumerate(idx)],
                              self.measured)
        self.started[idx] = True
        self.action_type.reset(idx)
        if self.speed_limits is not None:
            self.limits_kmh[idx] = self.speed_limits.high_kmh
        if self.history is not None:
            self.history.reset(idx, self._observation_rows()[idx])

    # ------------------------------------------------------------------ stepping
    def step(self, greens: np.ndarray, rngs: list[np.random.Generator],
             active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One cycle for all slots (or the ``active`` ones); returns (reward (n,), cost (n,)), 0 where
        inactive. ``rngs[i]`` draws slot i's sensor noise (its luck generator where the episode has a draw >= 1)."""
        k = self.sim.k.copy() if self.record else None
        self.action_type.commit()
        limits = None
        if self.speed_limits is not None:
            if self._asked_kmh is not None:  # else the limits shown are held
                shown = self.speed_limits.admissible(self._asked_kmh, self.limits_kmh)
                rows_on = slice(None) if active is None else np.asarray(active, dtype=bool)
                self.limits_kmh[rows_on] = shown[rows_on]
                self._asked_kmh = None
            limits = self.limits_kmh
        self.sim.step(greens, active, limits)
        m = self.measured
        m.read(self._every_row if active is None else np.asarray(active, dtype=bool))
        rows = slice(None) if active is None else active
        if self.record:
            idx = np.arange(self.n)[rows]
            self.history_occupancy[idx, k[idx]] = m.cell_occupancy_pct[idx]
            self.history_queue[idx, k[idx]] = m.queue_veh[idx] / self._storage
        sigma = self.config.sensor_noise
        if sigma > 0.0:
            for i in np.arange(self.n)[rows]:
                z = 1.0 + sigma * (rngs[i] if self.luck[i] is None else self.luck[i]).standard_normal((3, self.n_seg))
                m.occupancy_pct[i] = np.clip(m.occupancy_pct[i] * z[0], 0.0, 100.0)
                m.speed_kmh[i] = np.clip(m.speed_kmh[i] * z[1], 0.0, None)
                m.flow_vehph[i] = np.clip(m.flow_vehph[i] * z[2], 0.0, None)
        if self.faults is not None:
            self.faults.step(np.arange(self.n)[rows], m)
        for reading in self.readings.values():
            reading.step(np.arange(self.n)[rows], self.sim.time_of_day_h())
        cost = m.excess_vehh.copy()
        reward = m.tts_total_vehh * self._neg_reward_scale
        if self.shadow is not None:
            reward += self.shadow.step(self._dark, active).tts_total_vehh * self.config.reward_scale
        if self.config.storage_penalty > 0.0:
            reward -= self.config.storage_penalty * cost
        if self.config.congestion_penalty > 0.0:
            excess = np.maximum(m.occupancy_pct - self._critical_pct, 0.0).sum(axis=1)
            reward -= self.config.congestion_penalty * excess
        if active is not None:
            cost = np.where(active, cost, 0.0)
            reward = np.where(active, reward, 0.0)
        if self.history is not None:
            self.history.push(self._observation_rows(), active)
        return reward, cost

    def cycle_tts(self, active: np.ndarray | None = None) -> np.ndarray:
        """TTS (veh h) of the last cycle per slot (0 where not ``active``)."""
        tts = self.measured.tts_total_vehh.copy()
        return tts if active is None else np.where(active, tts, 0.0)

    def episode_kpis(self, i: int) -> dict:
        """The ``kpis`` entry of the last step's info of slot ``i``: the episode's KPIs of
        :mod:`ramp_env.plants.kpis` as NumPy scalars (``episode`` is left to the clients' wrappers:
        Gymnasium's ``RecordEpisodeStatistics``, SB3's ``Monitor``)."""
        return row_of(self.episode_kpis_of(np.array([i])), 0, numpy_scalars=True)

    def episode_kpis_of(self, idx: np.ndarray) -> dict:
        """The ``kpis`` entries of slots ``idx`` as arrays over ``idx`` (nested like :meth:`episode_kpis`)."""
        sim = self.sim
        return sim.kpis.summaries(idx, sim.network.ramp_names, sim.counters[idx])

    def render_frame(self, i: int, mode: str):
        """Rendering of slot ``i``: an RGB space-time image, or the text summary."""
        if mode == "ansi":
            net = self.sim.network
            m = self.measured
            return text_summary(float(self.sim.time_of_day_h()[i]), net.segment_names, m.occupancy_pct[i], m.speed_kmh[i],
                                net.ramp_names, m.queue_veh[i], self._storage, m.green_s[i])
        k = int(self.sim.k[i])
        return space_time_image(self.history_occupancy[i, :k], self.history_queue[i, :k], self.sim.n_cycles)

    @property
    def terminated(self) -> np.ndarray:
        """True where the episode reached the end of the scenario's horizon."""
        return self.sim.done

    def _observation_rows(self) -> np.ndarray:
        """This cycle's observation rows (n, dim), float32, of the observation type, clipped to [0, 1]."""
        rows = self._rows
        self.observation_type.fill(rows)
        if self.speed_limits is not None:
            rows[:, self.observation_type.dim:] = self.limits_kmh / self.speed_limits.high_kmh
        return rows

    def observations(self) -> np.ndarray:
        """Observations, shape (n, obs_dim), a new float32 array in [0, 1]; layout in :meth:`observation_layout`."""
        rows = self.history.flat() if self.history is not None else self._observation_rows()
        return rows.astype(np.float32)

    def observation_records(self) -> list[ObservationEntry]:
        """The record (feature, subject, lag) of each observation entry."""
        records = self.observation_type.records()
        if self.speed_limits is not None:
            records += [ObservationEntry(SPEED_LIMIT, "gantry", g.name) for g in self.speed_limits.gantries]
        return stacked_records(records, self.config.history_cycles)

    def observation_layout(self) -> list[str]:
        """Name of each observation entry (rendered from :meth:`observation_records`)."""
        return [e.name for e in self.observation_records()]

    def info_arrays(self, tts: np.ndarray | None = None, cost: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The cycle's measurements and counters as new arrays over slots (see the env docstring)."""
        info = self._info.arrays()
        if self.faults is not None:
            info["detector_fault"] = self.faults.flag.copy()
        for reading in self.readings.values():
            info.update(reading.info_arrays())
        if self.speed_limits is not None:
            info["speed_limit_kmh"] = self.limits_kmh.copy()
        if tts is not None:
            info["tts"] = tts
            info["cost"] = cost
        return info

    def info_row(self, i: int, tts: float | None = None, cost: float | None = None) -> dict[str, Any]:
        """Slot ``i``'s info: a new dict, vectors as new arrays, scalars as NumPy float64."""
        info = self._info.row(int(i))
        if self.faults is not None:
            info["detector_fault"] = self.faults.flag[int(i)].copy()
        for reading in self.readings.values():
            info.update(reading.info_row(int(i)))
        if self.speed_limits is not None:
            info["speed_limit_kmh"] = self.limits_kmh[int(i)].copy()
        if tts is not None:
            info["tts"] = np.float64(tts)
            info["cost"] = np.float64(cost)
        return info
