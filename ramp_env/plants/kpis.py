"""Episode KPIs, one definition for every policy.

* TTS (veh h): time spent in the system, split into mainline (cells), ramp queues and origin
  queue; the simulator sums dt * vehicles at the start of each internal step (k = 0 .. K-1).
* TTD (veh km): distance travelled on the mainline, dt * sum_c L_c (q_in,c + q_out,c)/2.
* Mean speed (km/h) = TTD / mainline TTS.
* Per ramp: maximum queue (veh, over internal steps), mean queue (veh, at cycle ends), time
  with the queue above storage (h); over all ramps, the veh h of queue above storage (the env's
  ``cost``, summed).
* Throughput (veh): vehicles that left the network (end of the motorway and off-ramps).
* Breakdowns: how many times a bottleneck broke down, and the bottleneck-hours spent broken
  (stochastic breakdown model, see :mod:`ramp_env.plants.simulator`).
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, field, fields

import numpy as np

from ramp_env.units import SECONDS_PER_HOUR


@dataclass
class EpisodeKPIs:
    """Running KPI sums for ``n`` scenarios with ``n_ramps`` ramps (arrays over scenarios).

    The simulator kernel adds to these arrays at the end of every cycle, in place, reading them by
    field name (:meth:`kernel_arrays`).
    """

    n: int
    n_ramps: int
    tts_mainline_vehh: np.ndarray = field(init=False)
    tts_origin_vehh: np.ndarray = field(init=False)
    tts_ramps_vehh: np.ndarray = field(init=False)
    ttd_vehkm: np.ndarray = field(init=False)
    queue_max_veh: np.ndarray = field(init=False)
    queue_sum_veh: np.ndarray = field(init=False)
    above_storage_s: np.ndarray = field(init=False)
    excess_vehh: np.ndarray = field(init=False)
    cycles: np.ndarray = field(init=False)
    breakdowns: np.ndarray = field(init=False)
    broken_s: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.tts_mainline_vehh = np.zeros(self.n)
        self.tts_origin_vehh = np.zeros(self.n)
        self.tts_ramps_vehh = np.zeros((self.n, self.n_ramps))
        self.ttd_vehkm = np.zeros(self.n)
        self.queue_max_veh = np.zeros((self.n, self.n_ramps))
        self.queue_sum_veh = np.zeros((self.n, self.n_ramps))
        self.above_storage_s = np.zeros((self.n, self.n_ramps))
        self.excess_vehh = np.zeros(self.n)
        self.cycles = np.zeros(self.n, dtype=np.int64)
        self.breakdowns = np.zeros(self.n, dtype=np.int64)
        self.broken_s = np.zeros(self.n)

    def kernel_arrays(self) -> tuple[np.ndarray, ...]:
        """The running sums as the kernel's named tuple (:data:`KpiArrays`, the fields after ``n_ramps``)."""
        return KpiArrays(*(getattr(self, f.name) for f in fields(self)[2:]))

    def reset(self, idx) -> None:
        for a in self.kernel_arrays():
            a[idx] = 0

    @property
    def tts_vehh(self) -> np.ndarray:
        """Total time spent (veh h) so far, per scenario."""
        return self.tts_mainline_vehh + self.tts_origin_vehh + self.tts_ramps_vehh.sum(axis=1)

    def summaries(self, idx, ramp_names, counters: np.ndarray) -> dict:
        """KPIs of scenarios ``idx`` as arrays over ``idx`` (``counters``: (len(idx), 2) [entered,
        exited] veh); the structure of :meth:`summary`."""
        tts_main = self.tts_mainline_vehh[idx]
        ttd = self.ttd_vehkm[idx]
        cycles = np.maximum(self.cycles[idx], 1)
        speed = np.zeros(len(tts_main))
        np.divide(ttd, tts_main, out=speed, where=tts_main > 0)
        return {
            "tts_vehh": self.tts_vehh[idx],
            "tts_mainline_vehh": tts_main,
            "tts_ramps_vehh": self.tts_ramps_vehh[idx].sum(axis=1),
            "tts_origin_vehh": self.tts_origin_vehh[idx],
            "ttd_vehkm": ttd,
            "mean_speed_kmh": speed,
            "max_queue_veh": {n: self.queue_max_veh[idx, r] for r, n in enumerate(ramp_names)},
            "mean_queue_veh": {n: self.queue_sum_veh[idx, r] / cycles for r, n in enumerate(ramp_names)},
            "time_above_storage_h": {n: self.above_storage_s[idx, r] / SECONDS_PER_HOUR for r, n in enumerate(ramp_names)},
            "excess_vehh": self.excess_vehh[idx],
            "throughput_veh": counters[:, 1].astype(float),
            "entered_veh": counters[:, 0].astype(float),
            "cycles": self.cycles[idx].astype(np.int64),
            "breakdowns": self.breakdowns[idx].astype(np.int64),
            "broken_h": self.broken_s[idx] / SECONDS_PER_HOUR,
        }

    def summary(self, i: int, ramp_names, counters: np.ndarray) -> dict:
        """KPIs of scenario ``i`` as plain Python numbers (``counters``: [entered, exited] veh)."""
        return row_of(self.summaries([i], ramp_names, np.asarray(counters)[None]), 0)



#: The running sums by name, the kernel's view of :class:`EpisodeKPIs` (generated from its fields).
KpiArrays = namedtuple("KpiArrays", [f.name for f in fields(EpisodeKPIs)[2:]])

def row_of(tree: dict, j: int, numpy_scalars: bool = False) -> dict:
    """Entry ``j`` of every array in a nested dict of arrays, as Python numbers (or NumPy scalars)."""
    return {k: row_of(v, j, numpy_scalars) if isinstance(v, dict) else (v[j] if numpy_scalars else v[j].item())
            for k, v in tree.items()}
