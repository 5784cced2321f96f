"""``oracle``: the best plan of each day found in hindsight (not an optimum), a non-causal reference (it knows the day in advance).

Per day, the green of every ramp is piecewise constant over blocks (``block_s``, 10 min: 24 blocks
x 3 ramps), dark signals included (:mod:`baselines.planning`); the override rule of the env stays
in force. The oracle knows the day exactly: its demand and breakdown draws come from the
simulator's snapshot taken right after the env drew the day, and every candidate row starts from
that snapshot. Objective: TTS + ``storage_penalty`` x veh h of ramp queue above storage.

Optimiser: CMA-ES (:mod:`baselines.cmaes`), batched over all days and candidates, warm-started
from the best of every given policy's realised greens on that day (their exact per-cycle greens,
replayed, are candidates too, so the result is never worse than any of them), then restarts
around the best found with half the step size (``runs``). ``seeds`` independent searches (each its
own generator stream) run from the same warm start; the best plan per day over all of them is kept.
The search's mean starts at least ``start_margin`` inside the box (a dark-signal warm start sits in
its corner) and out-of-box samples are mirrored back (``boundary``). The best schedule is replayed
in the env, so the oracle's KPIs come from the same code as every other policy's. What it finds is
the best *known* plan of a day, an upper bound on the optimum's TTS, not the optimum.

With speed limits (``warm_limits`` given, env option ``vsl``): every block also holds one limit per
gantry (:class:`baselines.planning.LimitCodec`), searched jointly with the greens; each warm start
comes with its realised limits (the highest limit for the ramp-only controllers: no restriction).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from baselines.cmaes import BOUNDARIES, BatchedCMAES
from baselines.planning import GreenCodec, LimitCodec, Rollout, block_cycles_of, check_schedule_options, day_generators
from baselines.pycma_batch import PycmaBatch
from ramp_env.plants.simulator import SimConfig
from ramp_env.road.signals import SIGNAL
from ramp_env.road.network import Network
from ramp_env.road.scenarios import Scenario


@dataclass(frozen=True)
class OracleParams:
    """Blocks (s, whole cycles dividing the horizon), green bounds (s, inside the signal's), dark
    signals allowed, CMA-ES population, generations per run, runs (1 + restarts), independent search
    seeds (the best per day kept), initial step (fraction of the green range), the smallest distance
    of the start mean from the box's faces (in [0, 0.5)), the boundary handling
    (:data:`baselines.cmaes.BOUNDARIES`), storage penalty (veh h of TTS per veh h above storage), seed.
    Evaluations per day: warm starts + ``seeds`` x ``runs`` x ``generations`` x ``popsize``."""

    block_s: float = 600.0
    green_min_s: float = SIGNAL.green_min_s
    green_max_s: float = SIGNAL.green_max_s
    allow_dark: bool = True
    popsize: int = 32
    generations: int = 80
    runs: int = 2
    seeds: int = 1
    sigma0: float = 0.25
    start_margin: float = 0.0
    boundary: str = "penalty"
    storage_penalty: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, low in (("popsize", 4), ("generations", 0), ("runs", 1), ("seeds", 1)):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= low):
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        if not (0.0 < self.sigma0 <= 1.0):
            raise ValueError(f"sigma0 must be in (0, 1], got {self.sigma0!r}")
        if not (0.0 <= self.start_margin < 0.5):
            raise ValueError(f"start_margin must be in [0, 0.5), got {self.start_margin!r}")
        if self.boundary not in BOUNDARIES:
            raise ValueError(f"boundary must be one of {BOUNDARIES}, got {self.boundary!r}")
        if not (np.isfinite(self.storage_penalty) and self.storage_penalty >= 0.0):
            raise ValueError(f"storage_penalty must be >= 0, got {self.storage_penalty!r}")

    @property
    def search_evaluations(self) -> int:
        """Candidate schedules the search evaluates per day (the warm starts not counted)."""
        return self.seeds * self.runs * self.generations * self.popsize


#: The searches a plan may use, by name: (mean0, sigma0, popsize, rngs, boundary) -> ask/tell. pycma
#: keeps its own box handling (:mod:`baselines.pycma_batch`), so ``boundary`` is the batched one's only.
OPTIMIZERS = {"cmaes": BatchedCMAES,
              "pycma": lambda mean, sigma, popsize, rngs, boundary: PycmaBatch(mean, sigma, popsize, rngs)}


@dataclass
class OracleResult:
    """Per day: the best greens (days, cycles, ramps) in s (a whole cycle = dark), their objective,
    where they came from (a warm start's name or ``"cma-es"``), the best objective after each
    generation (days, generations, over all seeds in turn), the planning wall time (s), the candidates
    evaluated per day, ``extra["seed_objective"]`` (days, seeds): the best objective each search
    seed reached alone (the best warm start's where it found nothing better), and with speed limits
    the best limits (days, cycles, gantries) in km/h."""

    greens_s: np.ndarray
    objective: np.ndarray
    source: list[str]
    warm_objective: dict[str, np.ndarray]
    convergence: np.ndarray
    wall_s: float
    evaluations: int = 0
    extra: dict = field(default_factory=dict)
    limits_kmh: np.ndarray | None = None


def plan_days(snapshots: Sequence[tuple], network: Network, scenario: Scenario, config: SimConfig,
              warm_starts: Mapping[str, np.ndarray], params: OracleParams = OracleParams(),
              day_keys: Sequence[int] | None = None, warm_limits: Mapping[str, np.ndarray] | None = None,
              draws: int = 1, optimizer: str = "cmaes") -> OracleResult:
    """The best green schedules of the days in ``snapshots`` (each taken at the start of its day).

    ``draws``: snapshots per day (day-major: the same day under ``draws`` draws of its luck); a
    plan is then scored by its mean objective over them (a sample-average plan: it knows the
    day's demand, not which draw comes), and the warm starts' greens are (days, cycles, ramps) too.

    ``warm_starts``: name -> realised greens (days, cycles, ramps) in s of a policy on those days.
    ``day_keys``: one integer per day (its demand seed): day i's search draws from
    ``default_rng([params.seed, day_keys[i]])``, so its plan does not depend on the other days of
    the batch; default: the days' positions. ``warm_limits``: name -> the same runs' speed limits
    (days, cycles, gantries) km/h, to plan the network's speed limits beside the greens (None: greens only).
    ``optimizer``: the search's CMA-ES, a key of :data:`OPTIMIZERS` (the project's batched one, or pycma).
    """
    t0 = time.perf_counter()
    if optimizer not in OPTIMIZERS:
        raise ValueError(f"optimizer: unknown {optimizer!r}; valid: {list(OPTIMIZERS)}")
    if not (isinstance(draws, (int, np.integer)) and draws >= 1 and len(snapshots) % draws == 0):
        raise ValueError(f"draws must be an int >= 1 dividing the {len(snapshots)} snapshots, got {draws!r}")
    n_days = len(snapshots) // draws
    n_cycles = scenario.n_cycles(config.cycle_s)
    block = block_cycles_of(params.block_s, config.cycle_s)
    check_schedule_options(block, params.green_min_s, params.green_max_s, config, n_cycles)
    codec = GreenCodec(block, params.green_min_s, params.green_max_s, config.cycle_s, params.allow_dark)
    n_ramps = len(network.onramps)
    names = list(warm_starts)
    if not names:
        raise ValueError("the oracle needs at least one warm start")
    warm = np.stack([np.asarray(warm_starts[k], dtype=float) for k in names], axis=1)  # (days, warm, cycles, ramps)
    if warm.shape != (n_days, len(names), n_cycles, n_ramps):
        raise ValueError(f"warm starts must be (days, cycles, ramps) = {(n_days, n_cycles, n_ramps)}")
    lim_codec = LimitCodec(block, network.vsl) if warm_limits is not None else None
    warm_lim = None
    if lim_codec is not None:
        warm_lim = np.stack([np.asarray(warm_limits[k], dtype=float) for k in names], axis=1)
    # 1. the warm starts, exactly
    exact = Rollout(network, scenario, config, n_days, len(names), params.storage_penalty, draws).run(snapshots, warm, warm_lim)
    evaluations = warm.shape[1]
    best_j = np.argmin(exact, axis=1)
    best_obj = exact[np.arange(n_days), best_j].copy()
    best_greens = warm[np.arange(n_days), best_j].copy()
    best_limits = warm_lim[np.arange(n_days), best_j].copy() if warm_lim is not None else None
    source = [names[j] for j in best_j]
    warm_obj = best_obj.copy()
    # 2. CMA-ES on block schedules from the best warm start, then restarts around the best found; per seed
    rollout = Rollout(network, scenario, config, n_days, params.popsize, params.storage_penalty, draws)
    start = codec.schedule(best_greens)
    if lim_codec is not None:  # block means of the limits, scaled to [0, 1], beside the greens
        start = np.concatenate([start, lim_codec.schedule(best_limits)], axis=2)
    width = start.shape[2]
    start = np.clip(start.reshape(n_days, -1), params.start_margin, 1.0 - params.start_margin)
    curve, per_seed = [], []
    for stream in range(params.seeds):
        rngs = day_generators(params.seed, day_keys, n_days, stream)
        mean, sigma = start.copy(), params.sigma0
        seed_obj, seed_x = warm_obj.copy(), start.copy()
        for _ in range(params.runs):
            es = OPTIMIZERS[optimizer](mean, sigma, params.popsize, rngs, params.boundary)
            for _ in range(params.generations):
                x = es.ask()
                xb = x.reshape(n_days, params.popsize, -1, width)
                greens = codec.greens(xb[..., :n_ramps], n_cycles)
                limits = lim_codec.limits(xb[..., n_ramps:], n_cycles) if lim_codec is not None else None
                f = rollout.run(snapshots, greens, limits)
                evaluations += params.popsize
                es.tell(f)
                j = np.argmin(f, axis=1)
                fj = f[np.arange(n_days), j]
                rows = np.flatnonzero(fj < seed_obj)
                seed_obj[rows], seed_x[rows] = fj[rows], x[rows, j[rows]]
                for r in np.flatnonzero(fj < best_obj):
                    best_obj[r], best_greens[r], source[r] = fj[r], greens[r, j[r]], "cma-es"
                    if limits is not None:
                        best_limits[r] = limits[r, j[r]]
                curve.append(best_obj.copy())
            mean, sigma = seed_x.copy(), sigma / 2.0
        per_seed.append(seed_obj)
    convergence = np.stack(curve, axis=1) if curve else np.zeros((n_days, 0))
    return OracleResult(best_greens, best_obj, source, dict(zip(names, exact.T)), convergence,
                        time.perf_counter() - t0, evaluations,
                        {"seed_objective": np.stack(per_seed, axis=1) if per_seed else np.zeros((n_days, 0))},
                        limits_kmh=best_limits)


def plan_task(task, warm_starts: Mapping[str, np.ndarray], params: OracleParams = OracleParams(),
              day_keys: Sequence[int] | None = None, warm_limits: Mapping[str, np.ndarray] | None = None,
              draws: int = 1, optimizer: str = "cmaes") -> OracleResult:
    """:func:`plan_days` on the days of a just-reset :class:`ramp_env.task.metering.MeteringTask` (its
    snapshots, network, scenario and plant). With the task's speed limits (env option ``vsl``): the
    metering-only optimum is planned first and joins the warm starts with no limit shown, so the
    joint plan of greens and limits is never worse than metering alone; ``warm_limits`` (name ->
    realised limits (days, cycles, gantries) km/h) default to the highest limit (no limit shown).
    ``draws``: the task's slots are ``draws`` per day (day-major; :func:`plan_days`); ``optimizer``: :func:`plan_days`'s."""
    snaps = [task.snapshot(i) for i in range(task.n)]
    args = (task.network, task.scenario, task.plant_config)
    if task.speed_limits is None:
        return plan_days(snaps, *args, warm_starts, params, day_keys=day_keys, draws=draws, optimizer=optimizer)
    no_limit = lambda greens: np.full((*greens.shape[:2], task.n_gantries), task.speed_limits.high_kmh)  # noqa: E731
    warm, limits = dict(warm_starts), dict(warm_limits or {})
    metering = plan_days(snaps, *args, warm, params, day_keys=day_keys, draws=draws, optimizer=optimizer)
    warm["oracle (metering)"] = metering.greens_s
    limits = {name: limits.get(name, no_limit(greens)) for name, greens in warm.items()}
    return plan_days(snaps, *args, warm, params, day_keys=day_keys, warm_limits=limits, draws=draws, optimizer=optimizer)
