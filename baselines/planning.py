"""What the model-based references share: green schedules in blocks, and batched rollouts of them.

A *schedule* holds one green per ramp per block of ``block_cycles`` cycles, as a value x in
[0, 1]: green = green_min + x (green_max + 1 s - green_min), and the top of the range (above
green_max + 0.5 s) means the signal is dark for the block, so dark signals are a schedule too.
A :class:`Rollout` runs many schedules from simulator snapshots in one batched simulator: the
candidate plans of the oracle and MPC are rows of it (no second copy of the physics).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np

from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import Network, SpeedLimits
from ramp_env.road.scenarios import Scenario


def check_schedule_options(block_cycles: int, green_min_s: float, green_max_s: float, config: SimConfig,
                           horizon_cycles: int | None = None) -> None:
    """ValueError unless the blocks are whole cycles (dividing ``horizon_cycles`` if given) and the
    bounds lie inside the signal's [green_min_s, green_max_s]."""
    if not (isinstance(block_cycles, (int, np.integer)) and block_cycles >= 1):
        raise ValueError(f"block must be a whole number >= 1 of {config.cycle_s:g} s cycles, got {block_cycles!r}")
    if horizon_cycles is not None and horizon_cycles % block_cycles:
        raise ValueError(f"blocks of {block_cycles} cycles do not divide the horizon of {horizon_cycles} cycles")
    lo, hi = config.signal.green_min_s, config.signal.green_max_s
    if not (lo <= green_min_s < green_max_s <= hi):
        raise ValueError(f"green bounds must satisfy {lo:g} <= green_min_s < green_max_s <= {hi:g} s, "
                         f"got [{green_min_s:g}, {green_max_s:g}]")


def block_cycles_of(block_s: float, cycle_s: float) -> int:
    """Cycles per block; ValueError unless ``block_s`` is whole cycles."""
    b = block_s / cycle_s
    if not (np.isfinite(b) and b >= 1 and abs(b - round(b)) < 1e-9):
        raise ValueError(f"block_s must be a whole number of {cycle_s:g} s cycles, got {block_s!r}")
    return int(round(b))


def day_generators(seed: int, day_keys: Sequence[int] | None, n: int, stream: int = 0) -> list[np.random.Generator]:
    """One search generator per problem, ``default_rng([seed, key])`` (``[seed, key, stream]`` for
    another independent search of the same problems, ``stream`` >= 1), so a day's search does not
    depend on the other days of its batch; ``day_keys`` (one integer per problem, its demand seed)
    defaults to the problems' positions. ValueError if the count is not ``n``."""
    keys = range(n) if day_keys is None else day_keys
    if len(keys) != n:
        raise ValueError(f"day_keys must hold one key per day ({n}), got {len(keys)}")
    return [np.random.default_rng([seed, int(key)] + ([int(stream)] if stream else [])) for key in keys]


def in_blocks(per_cycle: np.ndarray, block_cycles: int) -> np.ndarray:
    """Per-cycle values (..., cycles, columns) as (..., blocks, block_cycles, columns), the last
    cycle repeated to fill the last block."""
    v = np.asarray(per_cycle, dtype=float)
    n = v.shape[-2]
    n_blocks = -(-n // block_cycles)
    pad = n_blocks * block_cycles - n
    if pad:
        v = np.concatenate([v, np.repeat(v[..., -1:, :], pad, axis=-2)], axis=-2)
    return v.reshape(*v.shape[:-2], n_blocks, block_cycles, v.shape[-1])


class GreenCodec:
    """Schedules x in [0, 1] (..., blocks, ramps) <-> greens in s (..., cycles, ramps)."""

    def __init__(self, block_cycles: int, green_min_s: float, green_max_s: float, cycle_s: float, allow_dark: bool = True):
        self.block_cycles, self.lo, self.hi, self.cycle_s, self.allow_dark = block_cycles, green_min_s, green_max_s, cycle_s, allow_dark
        self.span = (green_max_s + (1.0 if allow_dark else 0.0)) - green_min_s

    def greens(self, x: np.ndarray, n_cycles: int) -> np.ndarray:
        """Greens (s) per cycle of the schedule ``x``; a whole cycle where the signal is dark."""
        g = self.lo + np.asarray(x) * self.span
        dark = g > self.hi + 0.5 if self.allow_dark else np.zeros(g.shape, bool)
        g = np.where(dark, self.cycle_s, np.clip(g, self.lo, self.hi))
        return np.repeat(g, self.block_cycles, axis=-2)[..., :n_cycles, :]

    def schedule(self, green_s: np.ndarray) -> np.ndarray:
        """The schedule closest to per-cycle greens (block means; dark blocks map to the top)."""
        g = in_blocks(green_s, self.block_cycles)
        dark = g >= self.cycle_s - 1e-9
        x = (np.clip(g, self.lo, self.hi) - self.lo) / self.span
        if self.allow_dark:
            x = np.where(dark, 1.0, x)
        return x.mean(axis=-2)


class LimitCodec:
    """Speed-limit schedules x in [0, 1] (..., blocks, gantries) <-> limits in km/h (..., cycles,
    gantries): limit = low + x (high - low), held over each block (the env's rules, steps and the
    largest change per cycle, are applied when they are shown: :meth:`Rollout.run`, the env)."""

    def __init__(self, block_cycles: int, vsl: SpeedLimits):
        self.block_cycles, self.vsl = block_cycles, vsl
        self.lo, self.span = vsl.low_kmh, vsl.high_kmh - vsl.low_kmh

    def limits(self, x: np.ndarray, n_cycles: int) -> np.ndarray:
        """Limits (km/h) per cycle of the schedule ``x``."""
        v = self.lo + np.clip(np.asarray(x), 0.0, 1.0) * self.span
        return np.repeat(v, self.block_cycles, axis=-2)[..., :n_cycles, :]

    def schedule(self, limits_kmh: np.ndarray) -> np.ndarray:
        """The schedule closest to per-cycle limits (block means; the last cycle repeats to fill a block)."""
        v = in_blocks(limits_kmh, self.block_cycles)
        return ((np.clip(v, self.lo, self.lo + self.span) - self.lo) / self.span).mean(axis=-2)


class Rollout:
    """Runs batches of per-cycle greens from snapshots in one simulator of ``problems x draws x per_problem`` rows.

    A problem has ``draws`` snapshots (the same day under several draws of its luck: a
    sample-average objective; default 1); rows ``[k * per_problem, (k + 1) * per_problem)`` start
    from snapshot k (problem ``k // draws``); :meth:`run` returns each candidate's objective over
    the run, averaged over its problem's draws: TTS (veh h) plus ``storage_penalty`` x veh h of
    ramp queue above storage.
    """

    def __init__(self, network: Network, scenario: Scenario, config: SimConfig, problems: int, per_problem: int,
                 storage_penalty: float, draws: int = 1):
        self.sim = Simulator(network, scenario, replace(config, metering=True), n=problems * draws * per_problem)
        self.problems, self.per_problem, self.storage_penalty, self.draws = problems, per_problem, storage_penalty, draws

    def run(self, snapshots: Sequence[tuple], green_s: np.ndarray, limits_kmh: np.ndarray | None = None,
            shown_kmh: np.ndarray | None = None) -> np.ndarray:
        """Objective (problems, per_problem) of greens (problems, per_problem, cycles, ramps) applied
        from the snapshots (``draws`` per problem, problem-major) for as many cycles as given or
        left in the horizon, averaged over each problem's draws.

        ``limits_kmh`` (problems, per_problem, cycles, gantries): speed limits asked beside them,
        shown as the env shows them (:meth:`ramp_env.road.network.SpeedLimits.admissible`) after
        ``shown_kmh`` (problems x draws, gantries; default the highest limit), the limits shown now."""
        sim, p, d = self.sim, self.per_problem, self.draws
        if len(snapshots) != self.problems * d or green_s.shape[:2] != (self.problems, p):
            raise ValueError(f"rollout: expected {self.problems * d} snapshots and greens of shape ({self.problems}, {p}, ...)")
        for j, snap in enumerate(snapshots):
            sim.restore(snap, np.arange(j * p, (j + 1) * p))
        start = sim.kpis.tts_vehh + self.storage_penalty * sim.kpis.excess_vehh
        if d > 1:  # every draw of a problem runs the same candidates
            green_s = np.repeat(green_s, d, axis=0)
            limits_kmh = None if limits_kmh is None else np.repeat(limits_kmh, d, axis=0)
        g = np.ascontiguousarray(green_s.reshape(sim.n, *green_s.shape[2:]))
        vsl = sim.network.vsl
        if limits_kmh is not None:
            lim = limits_kmh.reshape(sim.n, *limits_kmh.shape[2:])
            shown = (np.full((sim.n, lim.shape[-1]), vsl.high_kmh) if shown_kmh is None
                     else np.repeat(np.asarray(shown_kmh, float), p, axis=0))
        for c in range(g.shape[1]):
            active = ~sim.done
            if not active.any():
                break
            if limits_kmh is not None:
                shown = vsl.admissible(lim[:, c], shown)
            sim.step(np.ascontiguousarray(g[:, c]), None if active.all() else active,
                     None if limits_kmh is None else shown)
        end = sim.kpis.tts_vehh + self.storage_penalty * sim.kpis.excess_vehh
        objective = (end - start).reshape(self.problems, d, p)
        return objective[:, 0] if d == 1 else objective.mean(axis=1)
