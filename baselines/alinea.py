"""ALINEA (Papageorgiou et al. 1991) as the paper writes it, with the critical or the adaptive
setpoint, and PI-ALINEA (Wang, Kosmatopoulos, Papageorgiou & Papamichail 2014).

All act per ramp on the occupancy To of the ramp's measurement segment (To_1, To_4, To_7) and
feed back the *effective* green of the last cycle (measured ramp flow / saturation flow x cycle,
clipped to [15, 29] s): the anti-windup. When the ramp's demand runs below the commanded green's
rate, the commanded green would otherwise integrate up to 29 s while the ramp used, say, 22 s,
and metering would restrain nobody for minutes after the error turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from baselines.base import Controller, ControllerContext, Measurements, QueueManagement
from ramp_env.task.local_control import AdaptiveSetpoint, alinea_green_s
from ramp_env.road.signals import SIGNAL

__all__ = ["AdaptiveSetpoint", "Alinea", "AlineaParams", "PiAlinea", "PiAlineaParams", "SetpointController"]


class SetpointController(Controller):
    """A controller tracking To* per ramp: ``setpoint_fraction`` x the critical occupancy, or the
    adaptive rule started there (its bounds stay relative to the critical occupancy)."""

    def __init__(self, ctx: ControllerContext, adaptive: AdaptiveSetpoint | None, queue_management: QueueManagement | None,
                 setpoint_fraction: float = 1.0):
        super().__init__(ctx, queue_management)
        if not (math.isfinite(setpoint_fraction) and 0.0 < setpoint_fraction <= 2.0):
            raise ValueError(f"setpoint_fraction must be in (0, 2] (x critical occupancy), got {setpoint_fraction!r}")
        self.adaptive = adaptive
        self.setpoint_fraction = float(setpoint_fraction)
        #: a setpoint schedule (:mod:`baselines.schedules`: its ``scale(m, ctx)`` per row and ramp), None: none
        self.schedule = None

    def _allocate(self, n: int) -> None:
        self.setpoint = np.zeros((n, self.ctx.n_ramps))

    def _reset_rows(self, rows: np.ndarray) -> None:
        self.setpoint[rows] = self.setpoint_fraction * self.ctx.critical_occupancy_pct

    def _next_setpoint(self, m: Measurements) -> tuple[np.ndarray, np.ndarray]:
        """(setpoint used now, and the one for the next cycle); the state moves to the latter."""
        now = self.setpoint.copy()
        if self.schedule is not None:
            now *= self.schedule.scale(m, self.ctx)
        if self.adaptive is not None:
            ctx = self.ctx
            self.setpoint = self.adaptive.update(self.setpoint, m.speed_kmh, ctx.free_speed_kmh, ctx.critical_occupancy_pct)
        return now, self.setpoint


@dataclass(frozen=True)
class AlineaParams:
    """``k_i_s_per_pct``: integral gain K_I (s of green per % of occupancy error per cycle); the
    paper sets K_I = 1. ``setpoint_fraction``: To* (or the adaptive rule's start) as a fraction of
    the critical occupancy; 1 in the paper."""

    k_i_s_per_pct: float = 1.0
    setpoint_fraction: float = 1.0


class Alinea(SetpointController):
    """GD(k) = sat[15, 29](GD_eff(k-1) + K_I (To*(k) - To(k))), GD_eff(k-1) the effective green.

    ``adaptive=None`` gives ``alinea-critical`` (To* = critical occupancy of the diagram).
    """

    def __init__(self, ctx: ControllerContext, params: AlineaParams = AlineaParams(),
                 adaptive: AdaptiveSetpoint | None = AdaptiveSetpoint(), queue_management: QueueManagement | None = None):
        super().__init__(ctx, adaptive, queue_management, params.setpoint_fraction)
        self.params = params
        self.name = "alinea" if adaptive is not None else "alinea-critical"

    def _greens(self, m: Measurements) -> np.ndarray:
        setpoint, _ = self._next_setpoint(m)
        return alinea_green_s(m.effective_green_s(self.ctx), setpoint, m.occupancy_pct, self.params.k_i_s_per_pct)


@dataclass(frozen=True)
class PiAlineaParams:
    """Gains in s of green per % per cycle: Wang et al.'s K_P = 60 and K_I = 70 veh/h per %,
    converted with the signals' saturation flow and cycle (:data:`ramp_env.road.signals.SIGNAL`: 1800 veh/h,
    40 s, so 1 veh/h = 40/1800 s of green);
    ``setpoint_fraction``: To* as a fraction of the critical occupancy (1 in the paper)."""

    k_p_s_per_pct: float = 60.0 * SIGNAL.cycle_s / SIGNAL.saturation_flow_vehph_per_lane
    k_i_s_per_pct: float = 70.0 * SIGNAL.cycle_s / SIGNAL.saturation_flow_vehph_per_lane
    setpoint_fraction: float = 1.0


class PiAlinea(SetpointController):
    """GD(k) = GD_eff(k-1) - K_P (To(k) - To(k-1)) + K_I (To* - To(k)); critical setpoint by default."""

    name = "pi-alinea"

    def __init__(self, ctx: ControllerContext, params: PiAlineaParams = PiAlineaParams(),
                 adaptive: AdaptiveSetpoint | None = None, queue_management: QueueManagement | None = None):
        super().__init__(ctx, adaptive, queue_management, params.setpoint_fraction)
        self.params = params

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        self.previous_occupancy = np.zeros((n, self.ctx.n_ramps))
        self.started = np.zeros(n, dtype=bool)

    def _reset_rows(self, rows: np.ndarray) -> None:
        super()._reset_rows(rows)
        self.started[rows] = False

    def _greens(self, m: Measurements) -> np.ndarray:
        setpoint, _ = self._next_setpoint(m)
        prev_occ = np.where(self.started[:, None], self.previous_occupancy, m.occupancy_pct)
        self.previous_occupancy = m.occupancy_pct.copy()
        self.started[:] = True
        previous = m.effective_green_s(self.ctx)
        p = self.params
        return previous - p.k_p_s_per_pct * (m.occupancy_pct - prev_occ) + p.k_i_s_per_pct * (setpoint - m.occupancy_pct)
