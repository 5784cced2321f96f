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
  (stochastic breakdown model, see :mod:`ramp_env.dynamics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np


@dataclass
class EpisodeKPIs:
    """Running KPI sums for ``n`` scenarios with ``n_ramps`` ramps (arrays over scenarios).

    The simulator kernel adds to these arrays at the end of every cycle, in place; the fields
    after ``n`` and ``n_ramps`` are in the order it unpacks them.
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
        """The running sums in field order, the order the simulator kernel unpacks them."""
        return tuple(getattr(self, f.name) for f in fields(self)[2:])

    def reset(self, idx) -> None:
        for a in self.kernel_arrays():
            a[idx] = 0

    @property
    def tts_vehh(self) -> np.ndarray:
        """Total time spent (veh h) so far, per scenario."""
        return self.tts_mainline_vehh + self.tts_origin_vehh + self.tts_ramps_vehh.sum(axis=1)

    def summary(self, i: int, ramp_names, counters: np.ndarray) -> dict:
        """KPIs of scenario ``i`` as plain Python numbers (``counters``: [entered, exited] veh)."""
        tts_main = float(self.tts_mainline_vehh[i])
        cycles = max(int(self.cycles[i]), 1)
        return {
            "tts_vehh": float(self.tts_vehh[i]),
            "tts_mainline_vehh": tts_main,
            "tts_ramps_vehh": float(self.tts_ramps_vehh[i].sum()),
            "tts_origin_vehh": float(self.tts_origin_vehh[i]),
            "ttd_vehkm": float(self.ttd_vehkm[i]),
            "mean_speed_kmh": float(self.ttd_vehkm[i] / tts_main) if tts_main > 0 else 0.0,
            "max_queue_veh": {n: float(q) for n, q in zip(ramp_names, self.queue_max_veh[i])},
            "mean_queue_veh": {n: float(q) / cycles for n, q in zip(ramp_names, self.queue_sum_veh[i])},
            "time_above_storage_h": {n: float(s) / 3600.0 for n, s in zip(ramp_names, self.above_storage_s[i])},
            "excess_vehh": float(self.excess_vehh[i]),
            "throughput_veh": float(counters[1]),
            "entered_veh": float(counters[0]),
            "cycles": int(self.cycles[i]),
            "breakdowns": int(self.breakdowns[i]),
            "broken_h": float(self.broken_s[i]) / 3600.0,
        }
