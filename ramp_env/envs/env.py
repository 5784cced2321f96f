"""The single Gymnasium environment behind every suite id (``ramp_env/RampMetering-v2``, ...: :data:`ramp_env.suite.TASKS`)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ramp_env.task.config import EnvConfig
from ramp_env.task.metering import MeteringTask

RENDER_MODES = ["rgb_array", "ansi"]


def check_render_mode(render_mode: str | None) -> None:
    """ValueError unless ``render_mode`` is None or one of :data:`RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode: unknown value {render_mode!r}; valid: {RENDER_MODES} or None")


class RampMeteringEnv(gym.Env):
    """Coordinated ramp metering of the motorway of Join, Abouaissa & Fliess (2021).

    ## Description
    A 16.6 km, 7-segment motorway (3 lanes, 4 on S7) with on-ramps R1, R2, R3 merging at the
    upstream ends of S1, S4 and S7, simulated by a Godunov discretisation of LWR with data-derived
    (synthetic) speed-occupancy diagrams, stochastic breakdown with a capacity drop at merges and
    lane drops, and ramp queues (:mod:`ramp_env.plants.simulator`).
    One step is one 40 s signal cycle; the agent sets the green time of each ramp signal.

    ## Action space
    One of the kinds of :data:`ramp_env.task.actions.ACTION_TYPES` (option ``action``, a name or
    ``{"type": name, **params}``), each setting the green time of every ramp for the next 40 s
    cycle within [15, 29] s:

    * ``action="normalized"`` (default): ``Box(-1, 1, (3,), float32)`` mapped linearly onto [15, 29] s;
    * ``action="seconds"``: ``Box(15, 29, (3,))``;
    * ``action="discrete"``: ``MultiDiscrete([15, 15, 15])``, green = 15 s + action;
    * ``action="setpoint"``: ``Box(-1, 1, (3,))`` mapped onto an occupancy setpoint in [0.6, 1.1] x
      critical occupancy that an ALINEA inside the env tracks;
    * ``action="residual"``: ``Box(-1, 1, (3,))`` x 5 s added to the green of the paper's ALINEA
      running inside the env.

    Box actions outside the bounds are clipped to them. NaN or infinite values, a
    wrong shape or a non-numeric action raise ``ValueError`` and leave the state unchanged. The
    env's queue override replaces the green by the full cycle (40 s) when a ramp queue reaches 80 %
    of its storage; with ``metering=False`` signals are dark and actions are ignored.

    ## Observation space
    ``Box(0, 1, (14,), float32)``: occupancy/100 of S1..S7 (detectors at each segment's entry),
    queue/storage of R1..R3, applied green/40 s of R1..R3, elapsed fraction of the horizon; every
    entry clipped to [0, 1]. ``observation="rich"`` appends speed/150 km/h and flow/(2500 veh/h x
    lanes) of S1..S7, and measured arrivals/saturation flow and ramp flow/saturation flow of
    R1..R3 (34 entries). ``sensor_faults`` appends a detector fault flag per segment; a scenario
    with weather (``rain``, ``snow``) four weather entries: the last cycle's rain or snow and the day's forecast; one
    with a calendar (``calendar``) the day's type (one-hot) and a planned event's start; one with
    roadworks (``roadworks``) four entries: the lane closure in place and the published one.
    :meth:`MeteringTask.observation_layout` names each entry.

    ## Reward
    ``-reward_scale * TTS`` of the cycle (veh h: mainline + ramp queues + origin queue;
    ``reward_scale`` = 0.1 per veh h), minus ``storage_penalty`` (default 0) times the cycle's
    storage cost, the veh h of queue above storage (also ``info["cost"]``, for constrained RL),
    minus ``congestion_penalty`` (default 0, a shaping term for training) times the summed
    occupancy above critical (% points) of the segments' detectors.

    ## Starting state
    Free-flow equilibrium of the first cycle's demand, empty queues, at 06:00. The demand day is
    drawn from ``self.np_random`` (overall scale, peak shift, AR(1) noise), so ``reset(seed=s)``
    reproduces an episode bit for bit.

    ## Episode end
    At the scenario's horizon (10:00, 360 cycles, for the registered ids; a custom scenario's own
    horizon otherwise). The time of day is in the observation and the objective is the TTS of the
    horizon, so the end is a true terminal state: ``terminated=True`` (no bootstrapping). The ids
    are registered without ``max_episode_steps``, so no TimeLimit cuts a longer scenario;
    ``truncated`` is only set by a TimeLimit the user adds.

    ## Info
    A new dict every call (its arrays are views of one new block, :mod:`ramp_env.task.info`): ``time_h``;
    per segment ``occupancy_pct``, ``speed_kmh``, ``flow_vehph`` (detector readings, noisy with
    ``sensor_noise``); per ramp ``ramp_demand_vehph``,
    ``ramp_flow_vehph``, ``queue_veh``, ``queue_m``, ``green_s`` (applied), ``override``;
    ``origin_queue_veh``; with ``sensor_faults``, ``detector_fault`` (per segment); with weather,
    ``rain_capacity_loss`` (the capacity share the rain took in the last cycle) and ``rain_forecast``
    ([start_h, end_h, capacity share] of the day's forecast spell), ``snow_*`` on a snow scenario; with a calendar, ``day_type``
    (one-hot) and ``event_start_h`` (0 without an event); with roadworks, ``work_zone_plan``
    ([segment index, pick-up h, capacity share] of the published closure) and ``work_zone_loss``
    (the capacity share it took in the last cycle); counters ``vehicles`` (now in cells and queues), ``entered`` and ``exited``
    (since reset); after a step ``tts`` (veh h of the cycle) and ``cost``; scalars are NumPy
    float64. The last step adds ``kpis``: the episode's KPIs of :mod:`ramp_env.plants.kpis` (TTS, TTD,
    mean speed, queues, breakdowns, ...). ``episode`` is left to the wrappers that own it: Gymnasium's
    ``RecordEpisodeStatistics`` and SB3's ``Monitor`` add their ``r``/``l``/``t`` there, beside ``kpis``.

    ## Arguments
    ``gym.make("ramp_env/RampMetering-v2", **options)`` or ``RampMeteringEnv(config_dict)``: the
    options of :class:`ramp_env.task.config.EnvConfig` (their types, defaults, units and ranges: the
    documentation's env API page, generated from the code); unknown names raise
    :class:`ramp_env.task.config.UnknownOptionError` (a ``TypeError`` and a ``ValueError``).
    ``reset`` options: ``demand_seed``, ``nominal_day``, ``scenario`` (field overrides for one
    episode), ``draw`` (an int >= 0: the day's luck). ``reset(seed=day, options={"draw": k})`` is
    the case (day, k) of score version 2: the demand is the day's (the same for every k), the
    breakdown flows, the incident, sensor noise and detector faults come from draw k
    (:func:`ramp_env.task.draws.luck_generator`); draw 0, the default, is ``reset(seed=day)`` as before.

    ## Version history

    * v2 (ramp-env 0.3): the Godunov plant's breakdown flows floored at 0.8 x capacity
      (``breakdown_floor``); METANET (``plant="metanet"``) refitted to the plant card's field targets
      (a = 3, critical density from capacity); ``hegyi2005`` starts from Hegyi's initial state; the
      KPIs in ``info["kpis"]`` (``info["episode"]`` left to the wrappers); ``plant=`` (``model=`` a
      deprecated alias); Gymnasium's three autoreset modes on the native vector env; unknown options
      raise :class:`ramp_env.task.config.UnknownOptionError`. METANET numbers are not comparable with v1;
      Godunov numbers move only on days with a breakdown draw below the floor.
    * v1 (ramp-env 0.2): stochastic breakdown by default (a Weibull breakdown flow per bottleneck
      and day, a 5-min window trigger, hysteresis; ``breakdown="deterministic"`` restores the
      instant drop), HCM-shaped synthetic speed curves, a re-sized ``nominal`` demand (sized by
      the rule in its scenario file), ``RampMeteringLaneDrop`` is a 07:30-08:30 incident
      (``scenario="lane-drop-all"``: all morning), ramp flows in the rich observation (34
      entries), ``demand_scale``. Numbers are not comparable with v0. Added later in ramp-env 0.2,
      defaults and their numbers unchanged: the action kinds ``setpoint`` and ``residual`` (an
      ALINEA inside the env), observation entries as named records and ``history_cycles``, the
      METANET plant (``model="metanet"``) with Hegyi's benchmark ``hegyi2005``, and
      ``reward_baseline``.
    * v0 (ramp-env 0.1): deterministic drop at capacity, flat synthetic speed curves; retired.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 10}

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None, **kwargs: Any):
        check_render_mode(render_mode)
        self.config = EnvConfig.from_kwargs(config, **kwargs)
        self.render_mode = render_mode
        self.task = MeteringTask(self.config, 1, record=render_mode == "rgb_array")
        self.action_space = self.task.action_space
        self.observation_space = self.task.observation_space
        self._slot = np.zeros(1, dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.task.reset(self._slot, [self.np_random], options)
        return self.task.observations()[0], self.task.info_row(0)

    def step(self, action):
        greens = self.task.greens(action, single=True)  # validates before anything changes
        reward, cost = self.task.step(greens, [self.np_random])
        terminated = bool(self.task.cycle_index[0] >= self.task.horizon)  # task.terminated[0], without an array
        info = self.task.info_row(0, self.task.measured.tts_total_vehh[0], cost[0])
        if terminated:
            info["kpis"] = self.task.episode_kpis(0)
        return self.task.observations()[0], float(reward[0]), terminated, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'ansi'")
            return None
        return self.task.render_frame(0, self.render_mode)

