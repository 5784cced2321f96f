"""Demand-day seeds: disjoint, documented ranges.

A seed s means the demand day (and sensor noise) drawn from ``numpy.random.default_rng(s)``,
as ``env.reset(seed=s)`` does. Evaluation never uses a training seed.
"""

TEST = range(0, 100)
VALIDATION = range(100, 200)
TRAIN = range(1_000, 1_000_000_000)


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` or ``"3,5,8"`` or ``"0-4,10"`` -> list of ints (ranges inclusive)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, sep, hi = part.strip().partition("-")
            seeds.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
    except ValueError:
        raise ValueError(f"bad seed list {text!r}: use e.g. 0-9 or 1,2,3") from None
    if not seeds:
        raise ValueError("empty seed list")
    return seeds
