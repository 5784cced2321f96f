"""``mpc``: a causal model-predictive controller, the literature's model-based reference (Hegyi et
al. 2005; Sun et al. 2024 compare DRL with MPC and ALINEA).

Every ``replan_cycles`` cycles it optimises the greens of every ramp over a receding horizon of
``horizon_blocks`` blocks of ``block_cycles`` cycles, by CMA-ES on the simulator itself, and
applies the first block. What it is allowed to know, plainly:

* the **full simulator state** now (densities, queues, which bottlenecks are broken): a reference
  controller, not a field-deployable one (a field MPC would estimate it from detectors);
* a **forecast** of demand from measurements only: the scenario's profile scaled, per stream, by
  the ratio of what was measured over the last ``forecast_window_cycles`` cycles to the profile
  over those cycles. Measured, per cycle, as the env reports it (``info`` keys
  ``ramp_demand_vehph``, ``flow_vehph``, ``ramp_flow_vehph``; the simulator's detectors, without
  the env's optional sensor noise): each ramp's arrivals, and for the mainline origin the flow of
  the first segment's detector less the measured flows of the ramps merging into that segment
  (an underestimate while that detector sits in a queue). The past only: no future noise, no
  knowledge of the day's peak shift, never the true demand;
* **median breakdown flows**, not the day's draws;
* the **lanes in use now**, held for the whole horizon: an operator who knows an active incident
  (from the cycle it starts) but not when it will end, and nothing of an incident to come; so
  too the rain (capacity and speed) falling now, held: the MPC does not read the rain forecast;
  on a scenario with roadworks, the **published lane closure** (the permit: in place until its
  published pick-up, then lifted; from the last cycle the site reported on), and once the site
  reports it still in place after the pick-up (an overrun), that cycle's lanes, held;
* the env's **action set**: greens in [``green_min_s``, ``green_max_s``] (15-29 s), the queue
  override applied by the simulator as in the env. ``allow_dark=True`` (not the default, and not
  an env action) lets the planner switch a signal dark for a block, as the oracle may.

Objective over the horizon: TTS + ``storage_penalty`` x veh h of queue above storage. Warm start:
the previous plan shifted by one block (maximum green at the start of the day).

With the env option ``vsl`` it plans both actuators: each block also holds one speed limit per
gantry (:class:`baselines.planning.LimitCodec`, the env's range, steps and largest change per
cycle), searched jointly with the greens (warm start: the highest limit, no restriction); its
limits for the next cycle are :meth:`ModelPredictiveControl.speed_limits`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from baselines.cmaes import BatchedCMAES
from baselines.planning import GreenCodec, LimitCodec, Rollout, check_schedule_options, day_generators
from ramp_env.plants import plant_class
from ramp_env.road.signals import SIGNAL
from ramp_env.task.metering import MeteringTask


@dataclass(frozen=True)
class MpcParams:
    """Replanning period, block length and horizon (cycles, blocks), green bounds (s), dark signals
    (off: the env's action set; on: a privilege no env action has), CMA-ES population and
    generations per replan, initial step, forecast window (cycles), storage penalty, seed."""

    replan_cycles: int = 8
    block_cycles: int = 8
    horizon_blocks: int = 6
    green_min_s: float = SIGNAL.green_min_s
    green_max_s: float = SIGNAL.green_max_s
    allow_dark: bool = False  # True: non-default, the planner may also switch a signal dark (40 s)
    popsize: int = 16
    generations: int = 8
    sigma0: float = 0.2
    forecast_window_cycles: int = 15
    storage_penalty: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, low in (("replan_cycles", 1), ("horizon_blocks", 1), ("popsize", 4), ("generations", 1),
                          ("forecast_window_cycles", 1)):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= low):
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        if self.replan_cycles > self.block_cycles:
            raise ValueError(f"replan_cycles ({self.replan_cycles}) must not exceed block_cycles ({self.block_cycles})")


class ModelPredictiveControl:
    """Receding-horizon control of the ``n`` slots of ``task`` (a :class:`ramp_env.task.metering.MeteringTask`;
    privileged: it reads the simulator's state through the task's snapshots).

    ``day_keys``: one integer per scenario (its demand seed): scenario i's searches draw from
    ``default_rng([params.seed, day_keys[i]])``, so its greens do not depend on the other scenarios
    of the batch; default: the scenarios' positions."""

    name = "mpc"

    def __init__(self, task: MeteringTask, params: MpcParams = MpcParams(), day_keys: Sequence[int] | None = None):
        cfg, net = task.plant_config, task.network
        check_schedule_options(params.block_cycles, params.green_min_s, params.green_max_s, cfg)
        self.task, self.params = task, params
        self.codec = GreenCodec(params.block_cycles, params.green_min_s, params.green_max_s, cfg.cycle_s, params.allow_dark)
        self.n_ramps = len(net.onramps)
        self.vsl = task.speed_limits
        self.n_gantries = task.n_gantries
        self.limit_codec = LimitCodec(params.block_cycles, self.vsl) if self.vsl is not None else None
        self.horizon = params.block_cycles * params.horizon_blocks
        self.rollout = Rollout(net, task.scenario, cfg, task.n, params.popsize, params.storage_penalty)
        self.rngs = day_generators(params.seed, day_keys, task.n)
        self.profile = task.scenario.demand_days(net, cfg.cycle_s, [None])[0]  # (cycles, streams) veh/h
        self.head_ramps = np.flatnonzero(net.ramp_segment_index == 0)  # ramps merging into the first detector's segment
        # the median day's breakdown flows: no knowledge of the day's draws
        self.median = plant_class(cfg.plant)(net, cfg).breakdown_fractions(None, net.n_cells)
        self.plan_s = np.zeros(0)
        self.reset()

    def reset(self) -> None:
        """Forget the plans (start of new episodes)."""
        max_green = (self.params.green_max_s - self.params.green_min_s) / self.codec.span
        self.schedule = np.full((self.task.n, self.params.horizon_blocks, self.n_ramps), max_green)
        self.greens_now = self.codec.greens(self.schedule, self.horizon)
        # speed limits (vsl): the highest limit, no restriction, to start with
        self.limit_schedule = np.ones((self.task.n, self.params.horizon_blocks, self.n_gantries))
        self.limits_now = (self.limit_codec.limits(self.limit_schedule, self.horizon) if self.vsl is not None
                           else np.zeros((self.task.n, self.horizon, 0)))
        self.planned_at = np.full(self.task.n, -10**9)
        self.measured = np.full((self.task.n, *self.profile.shape), np.nan)  # veh/h per cycle, [origin, ramps...]

    def _measure(self) -> None:
        """Record the last cycle's measurements of every scenario (origin flow estimate, ramp arrivals)."""
        k, out = self.task.cycle_index, self.task.privileged_outputs
        rows = np.flatnonzero(k > 0)
        last = k[rows] - 1
        origin = out.flow_vehph[rows, 0] - out.ramp_flow_vehph[rows][:, self.head_ramps].sum(axis=1)
        self.measured[rows, last, 0] = np.maximum(origin, 0.0)
        self.measured[rows, last, 1:] = out.ramp_demand_vehph[rows]

    def forecast(self, i: int) -> np.ndarray:
        """Demand (veh/h) of scenario ``i`` from now to the end of the day (cycles, streams)."""
        w = self.params.forecast_window_cycles
        k = int(self.task.cycle_index[i])
        lo = max(0, k - w)
        seen = self.measured[i, lo:k]
        known = ~np.isnan(seen)
        if not known.any():
            return self.profile[k:].copy()
        expected = np.maximum(np.where(known, self.profile[lo:k], 0.0).sum(axis=0), 1e-9)
        ratio = np.where(known.any(axis=0), np.clip(np.nansum(seen, axis=0) / expected, 0.5, 1.5), 1.0)
        return self.profile[k:] * ratio

    def greens(self) -> np.ndarray:
        """Greens (s) for the next cycle of every scenario, (n, ramps); a whole cycle = dark (only with
        ``allow_dark``). Call it once per cycle, before stepping: it records the last cycle's measurements."""
        p, k = self.params, self.task.cycle_index
        self._measure()
        due = (k - self.planned_at) >= p.replan_cycles
        if due.any():
            self._replan(np.flatnonzero(due))
        offset = k - self.planned_at
        return self.greens_now[np.arange(self.task.n), offset]

    def speed_limits(self) -> np.ndarray:
        """The planned speed limits (km/h) of the next cycle, (n, gantries); call it after :meth:`greens`."""
        return self.limits_now[np.arange(self.task.n), self.task.cycle_index - self.planned_at]

    def _future_lanes(self, i: int, k: int, lanes: np.ndarray) -> np.ndarray:
        """The lanes in use scenario ``i`` is planned with from cycle ``k`` on, (cells,) or (cycles - k,
        cells), from its day's ``lanes`` (cycles, cells): the lanes now, held; with roadworks, the last
        reported cycle's lanes with the published closure taken out, times the published closure from
        cycle ``k`` on (lifted at its pick-up), or while it overruns (the site reported it in place in
        a cycle that started after the pick-up) the last reported cycle's lanes, held."""
        task = self.task
        board = task.roadworks
        plan = None if board is None else task.published_closures[i]
        if plan is None:
            return lanes[min(k, task.horizon - 1)]
        t0 = task.scenario.cycle_start_h(task.plant_config.cycle_s)
        last = max(min(k, task.horizon) - 1, 0)  # the last cycle the site has reported on (the first at the start)
        if k >= 1 and board.in_place[i] > 0.0 and t0[last] >= plan.end_h - 1e-9:  # overrunning: lifted when, unknown
            return lanes[last]
        published = plan.apply(np.ones_like(lanes), t0, task.network)  # the closure's factor per cycle and cell
        return lanes[last] / published[last] * published[k:]

    def _replan(self, rows: np.ndarray) -> None:
        task, p, n = self.task, self.params, self.task.n
        snaps = []
        for i in range(n):
            snap, k = task.snapshot(i), int(task.cycle_index[i])
            snap["demand_days"][k:] = self.forecast(i)
            snap["breakdown_fraction"][:] = self.median
            snap["lanes_schedules"][k:] = self._future_lanes(i, k, snap["lanes_schedules"])
            if "weather_speed_factor" in snap:  # the rain now, held
                snap["weather_speed_factor"][k:] = snap["weather_speed_factor"][min(k, task.horizon - 1)]
            snaps.append(snap)
        # warm start: the previous plan moved on by the cycles elapsed (in blocks), last block repeated
        shift = np.clip((task.cycle_index - self.planned_at) // p.block_cycles, 0, p.horizon_blocks)
        plan = np.concatenate([self.schedule, self.limit_schedule], axis=2)  # (n, blocks, ramps + gantries)
        mean = plan.copy()
        for i in rows:
            s = int(shift[i])
            if s:
                mean[i] = np.concatenate([plan[i, s:], np.repeat(plan[i, -1:], s, axis=0)])
        nr, width = self.n_ramps, self.n_ramps + self.n_gantries
        shown = self.task.limits_kmh if self.vsl is not None else None
        es = BatchedCMAES(mean.reshape(n, -1), p.sigma0, p.popsize, self.rngs)
        best_f = np.full(n, np.inf)
        best_x = mean.reshape(n, -1).copy()
        for _ in range(p.generations):
            x = es.ask()
            x[:, 0] = best_x  # keep the incumbent in the population
            xb = x.reshape(n, p.popsize, p.horizon_blocks, width)
            greens = self.codec.greens(xb[..., :nr], self.horizon)
            limits = self.limit_codec.limits(xb[..., nr:], self.horizon) if self.vsl is not None else None
            f = self.rollout.run(snaps, greens, limits, shown)
            es.tell(f)
            j = np.argmin(f, axis=1)
            better = f[np.arange(n), j] < best_f
            best_f = np.where(better, f[np.arange(n), j], best_f)
            best_x = np.where(better[:, None], x[np.arange(n), j], best_x)
        best = best_x[rows].reshape(len(rows), p.horizon_blocks, width)
        self.schedule[rows] = best[..., :nr]
        self.greens_now[rows] = self.codec.greens(self.schedule[rows], self.horizon)
        if self.vsl is not None:
            self.limit_schedule[rows] = best[..., nr:]
            self.limits_now[rows] = self.limit_codec.limits(self.limit_schedule[rows], self.horizon)
        self.planned_at[rows] = task.cycle_index[rows]
