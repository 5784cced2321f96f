"""The task's measurements of the last cycle: the one block that actions, observations, info,
rewards and controllers read (never the plant's own buffers).

:class:`MeasurementBlock` holds arrays over slots, owned by the block (copies, whatever the sensor
noise): per segment the detector readings after noise (occupancy %, speed km/h, flow veh/h); per
ramp the arrivals and the flow into the motorway (veh/h), the queue at the end of the cycle (veh,
and its length, m), the applied green (s) and the override flag; per slot the origin queue, the
vehicles in the system, the vehicles entered and exited so far (veh), the time of day at the
cycle's end (h), the cycles elapsed, the cycle's TTS (veh h, and each ramp queue's share) and its
veh h of ramp queue above storage; per cell the mean occupancy of the cycle (%). The float arrays
are columns of one block (slots, width) (:attr:`MeasurementBlock.floats`), so that a slot's row
is copied in one call (:mod:`ramp_env.task.info`). The task fills it from the simulator once per reset
and step (:meth:`MeasurementBlock.read`, one compiled call), then adds the sensor noise.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from ramp_env.bundle import bundle
from ramp_env.plants.base import CycleArrays
from ramp_env.units import SECONDS_PER_HOUR

#: What the block's derived readings are read from: the simulator's outputs and state, each cell's
#: length (km), each ramp's queue length per vehicle (m), the cycle (h) and the scenario's start (h).
_Sources = namedtuple("_Sources", ("out", "rho", "counters", "k", "cell_length_km", "queue_m_per_veh", "cycle_h",
                                   "start_h"))

#: The float arrays in their block's column order, each with its width: per segment, ramp, cell, or one
#: per slot (scalar). Named as the info entries (:data:`ramp_env.task.info.ENTRIES`) and, where the plant's
#: cycle output holds the same quantity, as its field (:class:`ramp_env.plants.base.CycleOutput`).
FLOATS = (("occupancy_pct", "segment"), ("speed_kmh", "segment"), ("flow_vehph", "segment"),
          ("ramp_demand_vehph", "ramp"), ("ramp_flow_vehph", "ramp"), ("queue_veh", "ramp"), ("queue_m", "ramp"),
          ("green_s", "ramp"), ("origin_queue_veh", "scalar"), ("vehicles", "scalar"), ("entered", "scalar"),
          ("exited", "scalar"), ("time_h", "scalar"), ("tts_total_vehh", "scalar"), ("ramp_tts_vehh", "ramp"),
          ("excess_vehh", "scalar"), ("cell_occupancy_pct", "cell"))

#: The float arrays the plant's cycle output holds under the same name, copied as they are (the rest are
#: derived), in two groups for the compiled read: arrays over (slots, ...), and one value per slot.
#: ``override`` (the one boolean array) is copied beside them.
_SHARED = [(name, kind) for name, kind in FLOATS if name in CycleArrays._fields]
COPIED = (tuple(name for name, kind in _SHARED if kind != "scalar"), tuple(name for name, kind in _SHARED if kind == "scalar"))


@dataclass
class MeasurementBlock:
    """The last cycle's measurements, arrays over slots (module docstring); updated in place."""

    occupancy_pct: np.ndarray
    speed_kmh: np.ndarray
    flow_vehph: np.ndarray
    ramp_demand_vehph: np.ndarray
    ramp_flow_vehph: np.ndarray
    queue_veh: np.ndarray
    queue_m: np.ndarray
    green_s: np.ndarray
    origin_queue_veh: np.ndarray
    vehicles: np.ndarray
    entered: np.ndarray
    exited: np.ndarray
    time_h: np.ndarray
    tts_total_vehh: np.ndarray
    ramp_tts_vehh: np.ndarray
    excess_vehh: np.ndarray
    cell_occupancy_pct: np.ndarray
    override: np.ndarray
    cycle: np.ndarray
    #: The block (slots, width) whose columns the float arrays are, in :data:`FLOATS` order.
    floats: np.ndarray
    #: Each float array's columns in :attr:`floats`: a slice, or the column of a per-slot one.
    columns: dict[str, slice | int]

    @classmethod
    def empty(cls, n: int, n_seg: int, n_ramps: int, n_cells: int) -> "MeasurementBlock":
        width = {"segment": n_seg, "ramp": n_ramps, "cell": n_cells, "scalar": 1}
        edges = np.cumsum([0] + [width[kind] for _, kind in FLOATS])
        columns = {name: int(a) if kind == "scalar" else slice(int(a), int(b))
                   for (name, kind), a, b in zip(FLOATS, edges[:-1], edges[1:])}
        floats = np.zeros((n, int(edges[-1])))
        return cls(**{name: floats[:, c] for name, c in columns.items()}, override=np.zeros((n, n_ramps), dtype=bool),
                   cycle=np.zeros(n, dtype=np.int64), floats=floats, columns=columns)

    def bind(self, sim) -> None:
        """Read from ``sim`` (a :class:`ramp_env.plants.simulator.Simulator`) from now on."""
        arrays = _Block(*(getattr(self, name) for name in _Block._fields))
        # pairs (the block's array, the plant's buffer): copies, never views, since the noise and the faults write
        # into the block and a caller must not reach the simulator's state through it
        copies = tuple(tuple((getattr(self, name), getattr(sim.out, name)) for name in group) for group in COPIED)
        queue_m_per_veh = np.array([r.queue_length_m(1.0) for r in sim.network.onramps])
        self._args = bundle((arrays, copies, _Sources(sim.out.arrays(), sim.rho, sim.counters, sim.k,
                                                      sim.network.cell_length_km_array, queue_m_per_veh,
                                                      sim.config.cycle_s / SECONDS_PER_HOUR, float(sim.scenario.start_h))))

    def read(self, rows: np.ndarray) -> None:
        """Copy the simulator's readings into the rows where ``rows`` (a boolean mask over slots) is True."""
        _read(self._args, rows)


_Block = namedtuple("_Block", [name for name, _ in FLOATS] + ["override", "cycle"])


@njit(cache=True, nogil=True, inline="always")
def _copy_rows(dst, src, rows):  # pragma: no cover - compiled by numba
    for i in range(rows.shape[0]):
        if rows[i]:
            for j in range(dst.shape[1]):
                dst[i, j] = src[i, j]


@njit(cache=True, nogil=True)
def _read(args, rows):  # pragma: no cover - compiled by numba
    """The block's rows where ``rows``, from the simulator (see :meth:`MeasurementBlock.read`); array
    by array, each streamed once."""
    m, (arrays, scalars), src = args.items
    o = src.out
    for dst, a in arrays:
        _copy_rows(dst, a, rows)
    for dst, a in scalars:
        for i in range(rows.shape[0]):
            if rows[i]:
                dst[i] = a[i]
    _copy_rows(m.override, o.override, rows)
    nr, nc = m.queue_veh.shape[1], src.rho.shape[1]
    for i in range(rows.shape[0]):
        if not rows[i]:
            continue
        vehicles = 0.0
        for j in range(nc):
            vehicles += src.rho[i, j] * src.cell_length_km[j]
        for r in range(nr):
            vehicles += o.queue_veh[i, r]
            m.queue_m[i, r] = o.queue_veh[i, r] * src.queue_m_per_veh[r]
            m.ramp_tts_vehh[i, r] = o.tts_vehh[i, 2 + r]
        m.vehicles[i] = vehicles + o.origin_queue_veh[i]
        m.entered[i] = src.counters[i, 0]
        m.exited[i] = src.counters[i, 1]
        m.cycle[i] = src.k[i]
        m.time_h[i] = src.k[i] * src.cycle_h + src.start_h
