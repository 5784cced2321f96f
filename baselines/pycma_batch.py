"""pycma (Hansen et al., the ``cma`` package) behind :class:`baselines.cmaes.BatchedCMAES`'s
interface: one ``cma.CMAEvolutionStrategy`` per problem, their candidates stacked so that one
simulator batch evaluates every problem's population at once.

The unit box is pycma's ``bounds`` option (its default boundary handler, ``BoundTransform``:
candidates mapped smoothly into the box, the update made in the unbounded space), so the
``boundary`` argument of :class:`~baselines.cmaes.BatchedCMAES` has no meaning here and is not
taken. Problem k's search draws from its own generator, so its
search does not depend on the other problems of the batch: pycma's normal draws come from that
generator (its ``randn`` option), never from numpy's global state, which it leaves unseeded and
untouched. ``cma`` is an optional dependency (the ``search`` extra).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def normals(rng: np.random.Generator):
    """pycma's ``randn(*shape)`` drawing from ``rng``."""
    return lambda *shape: rng.standard_normal(shape)


class PycmaBatch:
    """``K`` pycma searches sharing generations: ``mean0`` (K, d), ``sigma0`` (scalar), ``popsize``,
    one generator per problem. :meth:`ask` gives candidates (K, popsize, d) in [0, 1]; :meth:`tell`
    takes their fitnesses (K, popsize), lower is better."""

    def __init__(self, mean0: np.ndarray, sigma0: float, popsize: int, rngs: Sequence[np.random.Generator]):
        try:
            import cma
        except ImportError:
            raise ValueError("the pycma search needs the cma package: pip install 'ramp-env[search]'") from None
        m = np.clip(np.asarray(mean0, dtype=float), 0.0, 1.0)
        if m.ndim != 2 or len(rngs) != m.shape[0]:
            raise ValueError(f"mean0 must be (problems, dimension) with one generator per problem; got {m.shape}, "
                             f"{len(rngs)} generators")
        self.k, self.d, self.lam = m.shape[0], m.shape[1], int(popsize)
        options = {"bounds": [0.0, 1.0], "popsize": self.lam, "verbose": -9, "verb_log": 0, "verb_disp": 0}
        self.searches = [cma.CMAEvolutionStrategy(m[i], float(sigma0), {**options, "seed": np.nan, "randn": normals(rng)})
                         for i, rng in enumerate(rngs)]
        self._x: list[list[np.ndarray]] | None = None

    def ask(self) -> np.ndarray:
        """Candidates (K, popsize, d) in [0, 1]."""
        self._x = [es.ask() for es in self.searches]
        return np.clip(np.stack([np.stack(x) for x in self._x]), 0.0, 1.0)

    def tell(self, fitness: np.ndarray) -> None:
        """Update every search from the fitnesses (K, popsize) of the last :meth:`ask`."""
        if self._x is None:
            raise RuntimeError("tell() before ask()")
        f = np.asarray(fitness, dtype=float)
        if f.shape != (self.k, self.lam):
            raise ValueError(f"fitness must have shape {(self.k, self.lam)}, got {f.shape}")
        for es, x, fk in zip(self.searches, self._x, f):
            es.tell(x, fk.tolist())
        self._x = None
