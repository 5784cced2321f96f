"""The random streams of a day: the sub-envs' seeds, the reset options, and the day's luck and
demand-noise generators derived from its seed (every draw from a seeded numpy Generator).
"""

from __future__ import annotations

from typing import Any

import numpy as np


RESET_OPTIONS = ("demand_seed", "nominal_day", "scenario", "draw")
#: The spawn-key elements that mark a day's luck generators (:func:`luck_generator`) and its
#: demand-noise generators (:func:`noise_generator`).
LUCK_KEY, NOISE_KEY = 0x1CC, 0x401


def _derived(day_rng: np.random.Generator, key: int, draw: int) -> np.random.Generator:
    seq = day_rng.bit_generator.seed_seq
    return np.random.default_rng(np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, key, int(draw))))


def luck_generator(day_rng: np.random.Generator, draw: int) -> np.random.Generator:
    """Draw ``draw`` (>= 1) of a day's luck: a generator derived from the day's seed (the seed
    sequence of ``day_rng``, with spawn key ``(..., LUCK_KEY, draw)``), nothing drawn from ``day_rng``.
    It draws what a causal controller cannot know ahead: the breakdown flows, the incident, the
    sensor noise and the detector faults; the demand of the day stays ``day_rng``'s."""
    return _derived(day_rng, LUCK_KEY, draw)


def noise_generator(day_rng: np.random.Generator, draw: int) -> np.random.Generator:
    """Draw ``draw`` (>= 1) of a day's per-cycle demand noise, where the scenario's
    ``variation.noise_source`` is ``"luck"``: spawn key ``(..., NOISE_KEY, draw)`` of the day's seed,
    apart from :func:`luck_generator`'s (the breakdowns and the rest of the luck stay as they are)."""
    return _derived(day_rng, NOISE_KEY, draw)


def check_draws(value: Any, n: int) -> list[int]:
    """The ``draw`` reset option as one non-negative int per slot reset (``n``): an int for all,
    or a sequence of ``n``; ValueError otherwise."""
    draws = [value] * n if isinstance(value, (int, np.integer)) and not isinstance(value, bool) else value
    if not isinstance(draws, (list, tuple, np.ndarray)) or len(draws) != n or not all(
            isinstance(d, (int, np.integer)) and not isinstance(d, bool) and d >= 0 for d in draws):
        raise ValueError(f"reset option draw: an int >= 0 or a list of {n} ints >= 0 (one per sub-env reset), got {value!r}")
    return [int(d) for d in draws]


def sub_env_seeds(seed: int | list[int] | None, n: int) -> list[int | None]:
    """Integer seeds of ``n`` sub-envs: ``SeedSequence(seed).generate_state(n)`` for an int, the list
    itself for a list, None (fresh OS entropy) for None. ``RampMeteringEnv.reset(seed=seeds[i])``
    reproduces sub-env i of a vector env reset with ``seed``.
    """
    if seed is None:
        return [None] * n
    if isinstance(seed, (list, tuple, np.ndarray)):
        if len(seed) != n:
            raise ValueError(f"seed: {len(seed)} seeds for {n} sub-envs")
        return [None if s is None else int(s) for s in seed]
    return [int(x) for x in np.random.SeedSequence(int(seed)).generate_state(n)]
