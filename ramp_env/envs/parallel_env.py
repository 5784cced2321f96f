"""One agent per on-ramp: a PettingZoo ``ParallelEnv`` face over the same task and simulator core.

Requires the ``marl`` extra (pettingzoo). Agents are the network's ramp names (``"R1"``, ``"R2"``,
``"R3"`` on the paper's motorway). Every step is one 40 s cycle of the single-agent env: the
joint action (each agent's action for its own ramp) goes through the same action kind, the same
validation and the same kernel, so joint actions give, bit for bit, the trajectory of
:class:`ramp_env.envs.env.RampMeteringEnv` (tested).

* **Action** of an agent: its ramp's column of the env's action kind: ``Box(-1, 1, (1,))``
  (``normalized``, ``setpoint``, ``residual``), ``Box(15, 29, (1,))`` (``seconds``) or
  ``Discrete(15)`` (``discrete``). All agents must act each step; a missing, unknown or invalid
  action raises ``ValueError`` before anything changes.
* **Observation**: ``observation_scope="local"`` (default): the entries of the env's observation
  (kind ``observation``) about the agent's ramp (queue, green, and with ``rich`` its arrivals and
  flow), the segments around its merge (the one upstream, the merge segment, the one downstream;
  the edge segment repeats at the network's ends, so every agent has the same size) and the time
  of day. ``"neighbours"``: the local view with the entries of the nearest metered ramps upstream
  and downstream added (their queue and green: what HERO's coordination reads; the agent's own
  ramp repeats at the network's ends). ``"global"``: every agent gets the whole env observation. ``observation_layout(agent)``
  names the entries.
* **Reward**: ``reward="shared"`` (default): each agent gets the env's reward, -0.1 x TTS of the
  cycle. ``"local"``: -0.1 x (the TTS of the agent's ramp queue and of the mainline segments
  around its merge) in the cycle.
* **Episodes**: ``reset(seed=s)`` draws the day from the same generator as the single env;
  at the horizon every agent is terminated and ``agents`` empties. ``info[agent]`` is the env's
  info (the episode KPIs in ``info[agent]["kpis"]`` on the last step).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import logger, spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from ramp_env.envs.env import RENDER_MODES, check_render_mode
from ramp_env.task.observations import ObservationEntry
from ramp_env.task.config import EnvConfig
from ramp_env.task.draws import RESET_OPTIONS
from ramp_env.task.metering import MeteringTask
from ramp_env.units import SECONDS_PER_HOUR, density_vehpkm

SCOPES = ("local", "neighbours", "global")
REWARDS = ("shared", "local")


class RampMeteringParallelEnv(ParallelEnv):
    """Coordinated ramp metering with one agent per on-ramp (see the module docstring)."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 10, "name": "ramp_metering_v1"}

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None,
                 observation_scope: str = "local", reward: str = "shared", **kwargs: Any):
        check_render_mode(render_mode)
        if observation_scope not in SCOPES:
            raise ValueError(f"observation_scope: unknown value {observation_scope!r}; valid: {list(SCOPES)}")
        if reward not in REWARDS:
            raise ValueError(f"reward: unknown value {reward!r}; valid: {list(REWARDS)}")
        self.config = EnvConfig.from_kwargs(config, **kwargs)
        self.render_mode, self.observation_scope, self.reward_kind = render_mode, observation_scope, reward
        self.task = MeteringTask(self.config, 1, record=render_mode == "rgb_array")
        if self.task.speed_limits is not None:
            raise ValueError("vsl: the PettingZoo face has one agent per ramp and none for the gantries; use a Gymnasium face")
        net = self.task.network
        self.possible_agents = list(net.ramp_names)
        self.agents: list[str] = []
        self._slot = np.zeros(1, dtype=np.int64)
        self._np_random, _ = seeding.np_random()
        records = self.task.observation_records()
        n_seg = len(net.segments)
        self._columns, self._neighbourhood = {}, {}
        for r, name in enumerate(self.possible_agents):
            g = int(self.task.ramp_segment[r])
            near = [net.segment_names[min(max(j, 0), n_seg - 1)] for j in (g - 1, g, g + 1)]
            self._neighbourhood[name] = np.array([net.segment_index(s) for s in near])
            ramps = [name]
            if observation_scope == "neighbours":
                last = len(self.possible_agents) - 1
                ramps = [self.possible_agents[min(max(j, 0), last)] for j in (r - 1, r, r + 1)]
            cols = range(len(records)) if observation_scope == "global" else _local_columns(records, ramps, near)
            self._columns[name] = np.array(list(cols), dtype=np.int64)
        self._layout = [e.name for e in records]
        full = self.task.action_space
        if isinstance(full, spaces.MultiDiscrete):
            self._action_spaces = {a: spaces.Discrete(int(n)) for a, n in zip(self.possible_agents, full.nvec)}
        else:
            self._action_spaces = {a: spaces.Box(full.low[r:r + 1], full.high[r:r + 1], (1,), full.dtype)
                                   for r, a in enumerate(self.possible_agents)}
        self._observation_spaces = {a: spaces.Box(0.0, 1.0, (self._columns[a].size,), np.float32) for a in self.possible_agents}
        self._cell_lanes = net.cell_lanes
        self._cell_length = net.cell_length_km_array
        self._cell_segment = net.cell_segment

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_spaces[self._agent(agent)]

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[self._agent(agent)]

    def observation_layout(self, agent: str) -> list[str]:
        """Name of each entry of ``agent``'s observation."""
        return [self._layout[i] for i in self._columns[self._agent(agent)]]

    def _agent(self, agent: str) -> str:
        if agent not in self._columns:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Options as the single env's (``demand_seed``, ``nominal_day``, ``scenario``, ``draw``); other keys are
        ignored with a warning (PettingZoo's API test passes arbitrary ones)."""
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            logger.warn(f"reset: ignoring unknown option(s) {unknown}; valid: {list(RESET_OPTIONS)}")
            options = {k: v for k, v in options.items() if k in RESET_OPTIONS}
        self.task.reset(self._slot, [self._np_random], options)
        self.agents = list(self.possible_agents)
        info = self.task.info_row(0)
        return self._observations(), {a: dict(info) for a in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise ValueError("step() after the episode ended: call reset()")
        missing = sorted(set(self.agents) - set(actions))
        unknown = sorted(set(actions) - set(self.agents))
        if missing or unknown:
            raise ValueError(f"actions must hold one action per agent {self.agents}; missing {missing}, unknown {unknown}")
        sizes = [np.size(actions[a]) for a in self.possible_agents]
        if any(n != 1 for n in sizes):
            raise ValueError(f"each agent's action holds one value; got sizes {dict(zip(self.possible_agents, sizes))}")
        joint = np.concatenate([np.asarray(actions[a]).reshape(1) for a in self.possible_agents])
        greens = self.task.greens(joint, single=True)  # validates before anything changes
        reward, cost = self.task.step(greens, [self._np_random])
        terminated = bool(self.task.terminated[0])
        info = self.task.info_row(0, self.task.measured.tts_total_vehh[0], cost[0])
        if terminated:
            info["kpis"] = self.task.episode_kpis(0)
        rewards = self._rewards(float(reward[0]))
        obs = self._observations()
        agents = list(self.agents)
        if terminated:
            self.agents = []
        return (obs, rewards, {a: terminated for a in agents}, {a: False for a in agents}, {a: dict(info) for a in agents})

    def _observations(self) -> dict[str, np.ndarray]:
        full = self.task.observations()[0]
        return {a: full[self._columns[a]] for a in self.possible_agents}

    def _rewards(self, shared: float) -> dict[str, float]:
        if self.reward_kind == "shared":
            return {a: shared for a in self.possible_agents}
        m = self.task.measured
        # the kernel's mainline TTS is dt x sum of the cells' mean densities x lengths: per cell here
        mean_rho = density_vehpkm(m.cell_occupancy_pct[0], self._cell_lanes)
        tts_cell = self.task.cycle_s / SECONDS_PER_HOUR * mean_rho * self._cell_length
        tts_seg = np.bincount(self._cell_segment, tts_cell, minlength=len(self.task.network.segments))
        scale = self.config.reward_scale
        return {a: -scale * float(m.ramp_tts_vehh[0, r] + tts_seg[np.unique(self._neighbourhood[a])].sum())
                for r, a in enumerate(self.possible_agents)}

    def render(self):
        if self.render_mode is None:
            return None
        return self.task.render_frame(0, self.render_mode)

    def close(self) -> None:
        pass


def _local_columns(records: list[ObservationEntry], ramps: list[str], near: list[str]) -> list[int]:
    """Columns of a local view: every segment entry for each of the ``near`` segments and every ramp
    entry for each of the ``ramps`` (in those orders, repeated at the ends), and the rest (time of day)."""
    index = {(e.feature, e.subject, e.lag): i for i, e in enumerate(records)}
    cols, seen = [], set()
    for e in records:
        template = (e.feature, e.kind, e.lag)
        if e.kind == "segment":
            picks = [index[(e.feature, s, e.lag)] for s in near]
        elif e.kind == "ramp":
            picks = [index[(e.feature, r, e.lag)] for r in ramps]
        else:
            picks = [index[(e.feature, e.subject, e.lag)]]
        if template not in seen:
            seen.add(template)
            cols += picks
    return cols
