"""Demand-day seeds: disjoint, documented ranges.

A seed s means the demand day (and sensor noise) drawn from ``numpy.random.default_rng(s)``,
as ``env.reset(seed=s)`` does. Evaluation never uses a training seed.
"""

TEST = range(0, 100)
VALIDATION = range(100, 200)
TRAIN = range(1_000, 1_000_000_000)


def parse_seeds(text: str, option: str = "--seeds") -> list[int]:
    """``"0-9"`` or ``"3,5,8"`` or ``"0-4,10"`` -> sorted list of distinct non-negative ints (ranges
    inclusive); ValueError naming ``option`` for a malformed, reversed, negative or repeated entry."""
    seeds: list[int] = []
    for part in str(text).split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"{option}: bad seed list {text!r}: use non-negative integers, e.g. 0-9 or 1,2,3") from None
        if b < a:
            raise ValueError(f"{option}: range {part.strip()!r} runs backwards; write it low-high, e.g. {b}-{a}")
        seeds.extend(range(a, b + 1))
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise ValueError(f"{option}: seed(s) {repeated} given more than once in {text!r}")
    return seeds



def format_seeds(seeds: list[int]) -> str:
    """The inverse of :func:`parse_seeds`: seeds -> ``"0-4,10"`` (sorted, runs as ranges)."""
    runs: list[list[int]] = []
    for s in sorted(set(seeds)):
        if runs and s == runs[-1][1] + 1:
            runs[-1][1] = s
        else:
            runs.append([s, s])
    return ",".join(f"{a}-{b}" if b > a else f"{a}" for a, b in runs)
