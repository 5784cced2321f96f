"""The plants: one module each, one line each in :data:`PLANTS` (see :mod:`ramp_env.plants.base`).

* :mod:`ramp_env.plants.ctm`: Godunov/CTM discretisation of LWR with stochastic breakdown (default);
* :mod:`ramp_env.plants.metanet`: the second-order METANET model;
* :mod:`ramp_env.plants.cycle`: what every plant kernel does around its physics in one cycle;

and what runs them: :mod:`ramp_env.plants.simulator` (SimConfig, the batched Simulator over a
plant's kernels) and :mod:`ramp_env.plants.kpis` (the episode sums the kernels accumulate).
"""

from __future__ import annotations

from ramp_env.plants.base import Plant
from ramp_env.plants.ctm import CtmParams, CtmPlant
from ramp_env.plants.metanet import MetanetParams, MetanetPlant

#: The plants by name (``SimConfig.plant``, the env option ``plant``, the CLI's ``--plant``).
PLANTS: dict[str, type[Plant]] = {"ctm": CtmPlant, "metanet": MetanetPlant}


def plant_class(name: str) -> type[Plant]:
    """The plant called ``name``; ValueError listing the valid names."""
    if name not in PLANTS:
        raise ValueError(f"plant: unknown plant {name!r}; valid: {list(PLANTS)}")
    return PLANTS[name]


__all__ = ["PLANTS", "CtmParams", "MetanetParams", "Plant", "plant_class"]
