"""Detector faults: mainline detector stations that drop out or stick, per cycle, as a real
surveillance system sees them.

Each segment's detector station (its occupancy, speed and flow readings together: one cabinet,
one communication line) is a three-state Markov chain, stepped once per 40 s cycle:

* ``ok``: the reading passes (after the ``sensor_noise`` option's noise);
* ``dropout``: no data arrives. The system holds the station's last good reading and raises the
  station's fault flag (a missing sample is known at once: the poll timed out);
* ``stuck``: the station keeps reporting a constant (its last reading at the onset, or zero with
  ``stuck_value="zero"``, a loop stuck off). Nothing tells the system in real time: PeMS's
  diagnostics (Chen, Kwon, Rice, Skabardonis & Varaiya 2003, TRR 1855) judge a loop from the time
  series of many samples (a day of them: too many zero occupancies, occupancy without flow, too
  many very high occupancies, too little variation), not sample by sample, so a loop that goes
  stuck in the morning is not known to be bad that morning. By default a stuck station is never
  flagged within the episode; ``stuck_flag_after_min`` models a real-time constant-value check
  instead (flagged once stuck that long).

From ``ok`` a station enters ``dropout`` with probability a and ``stuck`` with probability b per
cycle, and leaves a fault with probability cycle / mean duration (geometric sojourns). The chain
is specified by its stationary shares (the field statistic) and the mean durations, and a, b
follow: a = r_d f_d / (1 - f_d - f_s), b = r_s f_s / (1 - f_d - f_s), r the leaving probability.
Each episode starts from the stationary distribution, so the share of faulty station-cycles is
the configured one from 06:00 on.

Default rates: Chen, Kwon & Varaiya, "The quality of loop data and the health of California's
freeway loop detectors" (PeMS Development Group, UC Berkeley, report for Caltrans on the
loop data of 2001-2002), give the
share of good samples per Caltrans district: D3 72 %, D4 24 %, D7 62 %, D8 41 %, D11 78 %,
D12 51 %, missing samples (mostly loops silent for whole months) making most of the rest and bad
samples (received, failing the statistical tests) a small fraction outside D4. We take the best
district, D11: 22 % of station-cycles not good, split as 19 % dropout and 3 % stuck (the split
is our assumption: the report says only that bad samples are a small fraction). The mean
durations (60 min dropout, 120 min stuck) are assumptions too: the report's month-long outages
would be a whole episode; we keep faults shorter than the 4 h peak so that they start and end
within an episode. The ramps' own detectors (arrivals, ramp flow, queue) stay healthy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ramp_env.road.network import finite_number
from ramp_env.options import fields_of
from ramp_env.units import SECONDS_PER_MINUTE

#: The stations' states, as stored in :attr:`DetectorFaults.state`.
OK, DROPOUT, STUCK = 0, 1, 2
STUCK_VALUES = ("last", "zero")


@dataclass(frozen=True)
class SensorFaults:
    """The fault model of the mainline detector stations (module docstring).

    dropout_share, stuck_share: stationary shares of station-cycles in each fault (fractions,
    together below 1); dropout_mean_min, stuck_mean_min: mean fault durations (min, at least one
    cycle); stuck_value: ``"last"`` (the reading at the onset repeats) or ``"zero"`` (occupancy,
    speed and flow read 0); stuck_flag_after_min: flag a stuck station once stuck this long (min),
    None (default) never within the episode.
    """

    dropout_share: float = 0.19
    dropout_mean_min: float = 60.0
    stuck_share: float = 0.03
    stuck_mean_min: float = 120.0
    stuck_value: str = "last"
    stuck_flag_after_min: float | None = None

    def __post_init__(self) -> None:
        for name in ("dropout_share", "stuck_share"):
            v = getattr(self, name)
            if not (finite_number(v) and 0.0 <= v < 1.0):
                raise ValueError(f"sensor_faults.{name} must be a fraction in [0, 1), got {v!r}")
        if self.dropout_share + self.stuck_share >= 1.0:
            raise ValueError(f"sensor_faults: dropout_share + stuck_share must be below 1, got "
                             f"{self.dropout_share + self.stuck_share!r}")
        for name in ("dropout_mean_min", "stuck_mean_min"):
            v = getattr(self, name)
            if not (finite_number(v) and 0.0 < v <= 1e6):
                raise ValueError(f"sensor_faults.{name} must be a duration in (0, 1e6] min, got {v!r}")
        if self.stuck_value not in STUCK_VALUES:
            raise ValueError(f"sensor_faults.stuck_value: unknown value {self.stuck_value!r}; valid: {list(STUCK_VALUES)}")
        v = self.stuck_flag_after_min
        if v is not None and not (finite_number(v) and 0.0 <= v <= 1e6):
            raise ValueError(f"sensor_faults.stuck_flag_after_min must be None or a duration in [0, 1e6] min, got {v!r}")

    @classmethod
    def from_option(cls, value: Any) -> "SensorFaults | None":
        """The model an env option asks for: None or False (off), True (the defaults), a dict of
        fields, or a :class:`SensorFaults`; ValueError otherwise, listing the valid fields."""
        if value is None or value is False:
            return None
        if value is True:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            return cls(**fields_of(cls, value, "sensor_faults"))
        raise ValueError(f"sensor_faults must be None, True, a dict of SensorFaults fields or a SensorFaults, got {value!r}")

    def leave_probability(self, cycle_s: float) -> tuple[float, float]:
        """Per-cycle probabilities of leaving a dropout and a stuck state (cycle / mean duration)."""
        cycle_min = cycle_s / SECONDS_PER_MINUTE
        return min(1.0, cycle_min / self.dropout_mean_min), min(1.0, cycle_min / self.stuck_mean_min)

    def transition_matrix(self, cycle_s: float) -> np.ndarray:
        """P[from, to] per cycle over (ok, dropout, stuck); ValueError when the onsets the shares
        need exceed 1 (a fault share too high for its duration at this cycle)."""
        r_d, r_s = self.leave_probability(cycle_s)
        ok = 1.0 - self.dropout_share - self.stuck_share
        a, b = r_d * self.dropout_share / ok, r_s * self.stuck_share / ok
        if a + b > 1.0:
            raise ValueError(f"sensor_faults: the shares need an onset probability {a + b:.3g} > 1 per cycle; "
                             "lengthen the mean durations or lower the shares")
        return np.array([[1.0 - a - b, a, b], [r_d, 1.0 - r_d, 0.0], [r_s, 0.0, 1.0 - r_s]])

    def stationary(self) -> np.ndarray:
        """The stationary shares of (ok, dropout, stuck)."""
        return np.array([1.0 - self.dropout_share - self.stuck_share, self.dropout_share, self.stuck_share])



class DetectorFaults:
    """The faults of the mainline stations of ``n`` slots: each slot's chain, its own generator
    (spawned from the episode's generator at reset), the held readings and the fault flags."""

    def __init__(self, model: SensorFaults, n: int, n_seg: int, cycle_s: float):
        self.model = model
        self.cumulative = np.cumsum(model.transition_matrix(cycle_s), axis=1)
        self.initial = np.cumsum(model.stationary())
        self.cumulative[:, -1] = self.initial[-1] = 1.0  # no rounding past the last state
        after = model.stuck_flag_after_min
        self.flag_after_cycles = None if after is None else math.ceil(after * SECONDS_PER_MINUTE / cycle_s)
        self.state = np.zeros((n, n_seg), np.int8)
        self.cycles_in_state = np.zeros((n, n_seg), np.int64)  # cycles since the state began (0: this cycle)
        self.flag = np.zeros((n, n_seg), bool)
        self.held = np.zeros((3, n, n_seg))  # each station's last good occupancy %, speed km/h, flow veh/h
        self.rngs: list[np.random.Generator | None] = [None] * n

    def reset(self, idx: np.ndarray, rngs: list[np.random.Generator], m) -> None:
        """New episodes in slots ``idx``: a generator spawned from ``rngs[j]`` (no draw from it, so
        its own stream is unchanged), states from the stationary distribution, held readings from
        ``m`` (a :class:`ramp_env.task.measurements.MeasurementBlock`, read for the initial state),
        then the faults applied to them."""
        idx = np.asarray(idx, dtype=np.int64)
        for j, i in enumerate(idx):
            self.rngs[i] = rngs[j].spawn(1)[0]
        u = self._draws(idx)
        self.state[idx] = (u[..., None] >= self.initial).sum(axis=-1)
        self.cycles_in_state[idx] = 0
        for held, r in zip(self.held, (m.occupancy_pct, m.speed_kmh, m.flow_vehph)):
            held[idx] = r[idx]
        self._apply(idx, m)

    def step(self, rows: np.ndarray, m) -> None:
        """One cycle of the chains of slots ``rows`` (indices), then the faults applied to their
        readings in ``m`` (after noise), in place."""
        rows = np.asarray(rows, dtype=np.int64)
        u = self._draws(rows)
        old = self.state[rows]
        new = (u[..., None] >= self.cumulative[old]).sum(axis=-1)  # the inverse of each row's CDF
        self.cycles_in_state[rows] = np.where(new == old, self.cycles_in_state[rows] + 1, 0)
        self.state[rows] = new
        self._apply(rows, m)

    def _draws(self, rows: np.ndarray) -> np.ndarray:
        """One uniform per station of each slot in ``rows``, from the slot's own generator."""
        return np.array([self.rngs[i].random(self.state.shape[1]) for i in rows]).reshape(rows.size, self.state.shape[1])

    def _apply(self, rows: np.ndarray, m) -> None:
        """Slots ``rows``: hold or freeze the faulty stations' readings, keep the healthy ones, set the flags."""
        state = self.state[rows]
        ok, dropout, stuck = state == OK, state == DROPOUT, state == STUCK
        zero = self.model.stuck_value == "zero"
        for held, r in zip(self.held, (m.occupancy_pct, m.speed_kmh, m.flow_vehph)):
            h = np.where(ok, r[rows], held[rows])
            held[rows] = h
            r[rows] = np.where(dropout, h, np.where(stuck, 0.0 if zero else h, r[rows]))
        flagged = dropout
        if self.flag_after_cycles is not None:
            flagged = flagged | (stuck & (self.cycles_in_state[rows] >= self.flag_after_cycles))
        self.flag[rows] = flagged
