"""The env's ``info`` entries (see :class:`ramp_env.env.RampMeteringEnv`): their layout and one
compiled fill of all of them.

Every step gathers the entries of the slots, from the task's measurements
(:class:`ramp_env.measurements.MeasurementBlock`), into one new float64 block, (slots, width), its
columns in :data:`ENTRIES` order, and ``override`` into a new boolean block (slots, ramps), in one
compiled call; the info dicts hold views of those blocks (new every step, so an info kept by the
caller never changes), scalars as NumPy float64 (a ``float`` subclass with a ``dtype``, which
clients such as torchrl read), ``override`` as booleans. One definition of the
values for every env face.
"""

from __future__ import annotations

from collections import namedtuple
from typing import Any

import numpy as np
from numba import njit

from ramp_env.bundle import bundle
from ramp_env.units import SECONDS_PER_HOUR

#: Entries in info order: (name, "segment" | "ramp" | "scalar").
ENTRIES = (
    ("time_h", "scalar"), ("occupancy_pct", "segment"), ("speed_kmh", "segment"), ("flow_vehph", "segment"),
    ("ramp_demand_vehph", "ramp"), ("ramp_flow_vehph", "ramp"), ("queue_veh", "ramp"), ("queue_m", "ramp"),
    ("green_s", "ramp"), ("override", "ramp"), ("origin_queue_veh", "scalar"), ("vehicles", "scalar"),
    ("entered", "scalar"), ("exited", "scalar"),
)


class InfoBlock:
    """The info entries of a :class:`ramp_env.task.MeteringTask`'s slots, from its measurements
    (:class:`ramp_env.measurements.MeasurementBlock`, updated in place)."""

    def __init__(self, task) -> None:
        m, net = task.measured, task.network
        queue_m_per_veh = np.array([r.queue_length_m(1.0) for r in net.onramps])
        self._sources = bundle(_Sources(m.occupancy_pct, m.speed_kmh, m.flow_vehph, m.demand_vehph, m.ramp_flow_vehph,
                                        m.queue_veh, queue_m_per_veh, m.green_s, m.override, m.cycle, m.origin_queue_veh,
                                        m.vehicles, m.entered_veh, m.exited_veh, task.cycle_s / SECONDS_PER_HOUR,
                                        float(task.scenario.start_h)))
        width = {"segment": task.n_seg, "ramp": task.n_ramps, "scalar": 1}
        numbers = [(name, kind) for name, kind in ENTRIES if name != "override"]
        edges = np.cumsum([0] + [width[kind] for _, kind in numbers])
        self.width, self._n_ramps = int(edges[-1]), task.n_ramps
        # per entry in ENTRIES order: (block: 0 the numbers, 1 the flags; a vector's slice, or a scalar's column)
        at = {name: (0, slice(int(a), int(b)) if kind != "scalar" else int(a)) for (name, kind), a, b in zip(numbers, edges[:-1], edges[1:])}
        at["override"] = (1, slice(None))
        self._columns = [(name, *at[name]) for name, _ in ENTRIES]

    def _blocks(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """New blocks of slots ``lo`` .. ``hi - 1``: the numbers (rows, width) and the override flags (rows, ramps)."""
        b, flags = np.empty((hi - lo, self.width)), np.empty((hi - lo, self._n_ramps), dtype=np.bool_)
        _fill(b, flags, self._sources, lo, hi)
        return b, flags

    def row(self, i: int) -> dict[str, Any]:
        """Slot ``i``'s entries: a new dict, vectors as new arrays, scalars as NumPy float64."""
        b, flags = self._blocks(i, i + 1)
        blocks = (b[0], flags[0])
        return {name: blocks[k][col] for name, k, col in self._columns}

    def arrays(self) -> dict[str, np.ndarray]:
        """Every slot's entries, as new arrays over slots."""
        blocks = self._blocks(0, self._sources.items.cycle.shape[0])
        return {name: blocks[k][:, col] for name, k, col in self._columns}


#: What the entries are filled from: the task's measurements, each ramp's queue length per vehicle
#: (m), the cycle (h) and the scenario's start (h).
_Sources = namedtuple("_Sources", ("occupancy_pct", "speed_kmh", "flow_vehph", "demand_vehph", "ramp_flow_vehph", "queue_veh",
                                   "queue_m_per_veh", "green_s", "override", "cycle", "origin_queue_veh", "vehicles",
                                   "entered_veh", "exited_veh", "cycle_h", "start_h"))


@njit(cache=True, nogil=True)
def _fill(block, flags, sources, lo, hi):  # pragma: no cover - compiled by numba
    """Rows ``lo`` .. ``hi - 1`` of the info blocks: the numbers in :data:`ENTRIES` order (override left
    out) and the override flags."""
    m = sources.items
    ns, nr = m.occupancy_pct.shape[1], m.queue_veh.shape[1]
    for i in range(lo, hi):
        b = block[i - lo]
        b[0] = m.cycle[i] * m.cycle_h + m.start_h
        c = 1
        for src in (m.occupancy_pct, m.speed_kmh, m.flow_vehph):
            for g in range(ns):
                b[c] = src[i, g]
                c += 1
        for src in (m.demand_vehph, m.ramp_flow_vehph, m.queue_veh):
            for r in range(nr):
                b[c] = src[i, r]
                c += 1
        for r in range(nr):
            b[c] = m.queue_veh[i, r] * m.queue_m_per_veh[r]
            c += 1
        for r in range(nr):
            b[c] = m.green_s[i, r]
            c += 1
            flags[i - lo, r] = m.override[i, r]
        b[c] = m.origin_queue_veh[i]
        b[c + 1] = m.vehicles[i]
        b[c + 2] = m.entered_veh[i]
        b[c + 3] = m.exited_veh[i]
