"""HERO, HEuristic Ramp-metering coOrdination (Papamichail & Papageorgiou 2008, "Traffic-responsive
linked ramp-metering control", IEEE T-ITS 9(1), and TRR 2047; Papamichail, Papageorgiou, Vong &
Gaffney 2010, TRR 2178, the Monash Freeway implementation).

Every ramp i runs local ALINEA with queue control; a ramp whose queue fills while its merge runs
near critical becomes a *master* and makes the ramps upstream of it *slaves* that store vehicles
for it, so that the ramps share the queue in proportion to their storage. In green times (s) per
40 s cycle, with T the cycle, w the queue (veh), d the arrivals of the last cycle (veh/h), S the
saturation flow (veh/h of green) and To the occupancy of the ramp's measurement segment (%):

* local ALINEA, the papers' eq. r(k) = r(k-1) + K_R (To* - To(k)), here as
  g_A(k) = g_eff(k-1) + K_I (To* - To(k)), To* = ``setpoint_fraction`` x To_cr (the papers target
  the critical occupancy), g_eff the effective green (anti-windup, see :mod:`baselines.alinea`);
* maximum-queue control (Smaragdis & Papageorgiou 2003), r_w(k) = d(k-1) - (w_max - w(k)) / T,
  the ordered rate never below it: :class:`baselines.base.QueueManagement` with
  w_max = ``max_queue_fraction`` x storage;
* minimum-queue control of a slave j, r_min(k) = d(k-1) - (w_min,j - w_j(k)) / T, the slave's
  rate never *above* it while the queue is below its target, so it holds vehicles back:
  g_j = min(g_A,j, r_min,j / S x T), then max with the queue-control bound;
* the equalisation rule: a slave's target is the master's relative queue times its own w_max,
  w_min,j = (w_M / w_max,M) x w_max,j, so that the relative queues w / w_max of the cluster equalise;
* activation: ramp i becomes master when w_i / w_max,i >= ``activation`` and its merge runs near
  critical, To_i >= ``occupancy_activation`` x To_cr,i; it recruits its nearest upstream ramp, and
  the next one upstream when the furthest slave's relative queue reaches ``recruit_share`` x the
  master's (the slave is nearly equalised and can store no more for it);
* release (deactivation): the master and its slaves are released when w_M / w_max,M falls below
  ``release`` (< ``activation``: the hysteresis keeps the cluster from chattering).

**Thresholds.** The sources reachable while writing this held only the papers' abstracts, not
their parameter values, so the defaults are stated assumptions, not the papers' numbers:
activation at 30 % of w_max (a queue well formed but far from full), release at 15 % (half of it,
for hysteresis), the merge "near critical" at 90 % of To_cr, recruitment at 80 % equalisation.
``hero-tuned`` (:mod:`baselines.tuned`) tunes them, with the setpoint and gain, on validation days. w_max is 75 % of storage, below the env's
80 % queue override, so that HERO's own queue control acts before the override does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from baselines.alinea import SetpointController
from baselines.base import ControllerContext, Measurements, QueueManagement
from ramp_env.task.local_control import alinea_green_s
from ramp_env.units import SECONDS_PER_HOUR


@dataclass(frozen=True)
class HeroParams:
    """HERO's parameters (see the module docstring): ALINEA's ``k_i_s_per_pct`` (s of green per %)
    and ``setpoint_fraction`` (x To_cr); ``max_queue_fraction``: w_max as a fraction of storage;
    ``activation``, ``release``: relative queues w / w_max that make and unmake a master;
    ``occupancy_activation``: To / To_cr above which the master's merge counts as near critical;
    ``recruit_share``: relative queue of the furthest slave, as a fraction of the master's, that
    recruits the next ramp upstream."""

    k_i_s_per_pct: float = 1.0
    setpoint_fraction: float = 1.0
    max_queue_fraction: float = 0.75
    activation: float = 0.3
    release: float = 0.15
    occupancy_activation: float = 0.9
    recruit_share: float = 0.8

    def __post_init__(self) -> None:
        checks = {
            "k_i_s_per_pct": (self.k_i_s_per_pct, 0.0, 10.0), "setpoint_fraction": (self.setpoint_fraction, 0.0, 2.0),
            "max_queue_fraction": (self.max_queue_fraction, 0.0, 1.0), "activation": (self.activation, 0.0, 1.0),
            "release": (self.release, 0.0, 1.0), "occupancy_activation": (self.occupancy_activation, 0.0, 2.0),
            "recruit_share": (self.recruit_share, 0.0, 1.0),
        }
        for name, (v, lo, hi) in checks.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo < v <= hi):
                raise ValueError(f"HeroParams.{name} must be in ({lo:g}, {hi:g}], got {v!r}")
        if not self.release < self.activation:
            raise ValueError(f"HeroParams.release ({self.release}) must be below activation ({self.activation})")


class Hero(SetpointController):
    """HERO (``hero``): local ALINEA with queue control per ramp, coordinated by master/slave clusters.

    State per sub-env and ramp: ``master`` (bool), ``depth`` (how many upstream ramps the master
    has recruited) and, after each :meth:`greens`, ``min_queue_veh`` (the slave's target, veh; 0
    where the ramp is no slave).
    """

    name = "hero"

    def __init__(self, ctx: ControllerContext, params: HeroParams = HeroParams(),
                 queue_management: QueueManagement | None = None):
        qm = QueueManagement(params.max_queue_fraction) if queue_management is None else queue_management
        super().__init__(ctx, None, qm, params.setpoint_fraction)
        self.params = params
        self.w_max = params.max_queue_fraction * ctx.storage_veh
        # ramps from upstream to downstream (by the segment they merge into), and each one's rank
        self.upstream_order = np.argsort(ctx.segment, kind="stable")
        self.rank = np.empty(ctx.n_ramps, dtype=np.int64)
        self.rank[self.upstream_order] = np.arange(ctx.n_ramps)

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        self.master = np.zeros((n, self.ctx.n_ramps), dtype=bool)
        self.depth = np.zeros((n, self.ctx.n_ramps), dtype=np.int64)
        self.min_queue_veh = np.zeros((n, self.ctx.n_ramps))

    def _reset_rows(self, rows: np.ndarray) -> None:
        super()._reset_rows(rows)
        self.master[rows] = False
        self.depth[rows] = 0
        self.min_queue_veh[rows] = 0.0

    def _coordinate(self, m: Measurements) -> np.ndarray:
        """Update masters and clusters from this cycle's measurements; the slaves' queue targets (veh)."""
        p, ctx = self.params, self.ctx
        rho = m.queue_veh / self.w_max
        near_critical = m.occupancy_pct >= p.occupancy_activation * ctx.critical_occupancy_pct
        has_upstream = (self.rank > 0)[None, :]
        activate = ~self.master & (rho >= p.activation) & near_critical & has_upstream
        released = self.master & (rho < p.release)
        self.master = (self.master | activate) & ~released
        self.depth[activate] = 1
        self.depth[~self.master] = 0
        target = np.zeros_like(rho)
        for i in range(ctx.n_ramps):
            rows = self.master[:, i]
            if not np.any(rows):
                continue
            r = self.rank[i]
            # recruit the next ramp upstream once the furthest slave has nearly equalised
            furthest = self.upstream_order[np.maximum(r - self.depth[:, i], 0)]
            full = rho[np.arange(rho.shape[0]), furthest] >= p.recruit_share * rho[:, i]
            grow = rows & full & (self.depth[:, i] < r)
            self.depth[grow, i] += 1
            for k in range(1, r + 1):
                j = self.upstream_order[r - k]
                slave = rows & (self.depth[:, i] >= k)
                target[slave, j] = np.maximum(target[slave, j], rho[slave, i] * self.w_max[j])
        self.min_queue_veh = target
        return target

    def _greens(self, m: Measurements) -> np.ndarray:
        ctx = self.ctx
        setpoint, _ = self._next_setpoint(m)
        g = alinea_green_s(m.effective_green_s(ctx), setpoint, m.occupancy_pct, self.params.k_i_s_per_pct)
        target = self._coordinate(m)
        r_min_vehph = m.ramp_demand_vehph - (target - m.queue_veh) * SECONDS_PER_HOUR / ctx.cycle_s
        g_min_queue = r_min_vehph / ctx.saturation_vehph * ctx.cycle_s
        return np.where(target > 0.0, np.minimum(g, g_min_queue), g)
