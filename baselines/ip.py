"""Model-free control: the intelligent proportional (iP) controller of Fliess & Join (2013), as
the paper applies it to ramp metering (its Sections 2.1 and 3.2.2).

Ultra-local model per ramp: dTo/dt = F + alpha * GD, closed by
GD = (dTo*/dt - F_hat - K_P (To - To*)) / alpha, with To* the paper's adaptive setpoint.

**Time unit.** The paper leaves it implicit. Here time and green are counted in minutes
(``time_unit_s`` = 60), the paper's unit for flows (veh/min), so that with alpha = 30 and
K_P = 0.5 (the paper's values):

* alpha * GD (about 10 %/min for a 20 s green) and dTo/dt have the same magnitude, as the
  ultra-local model asks;
* in incremental form the iP's integral gain is K_P / alpha = 1/60 min of green per % = 1 s/%,
  exactly ALINEA's K_I: the paper's Section 2.3 says both are then close;
* the sampling period h = one 40 s cycle = 2/3 min gives K_P h = 1/3, inside (0, 2) where the
  discrete loop e(k+1) = (1 - K_P h) e(k) is stable.

**Estimating F**, by ``estimator``:

* ``"one-step"``: F_hat(k) = (To(k) - To(k-1)) / h - alpha GD(k-1), the paper's eq. (Fest);
* ``"algebraic"``: the paper's integral formula
  F_hat(t) = -(6/tau^3) int_{t-tau}^{t} [(tau - 2 sigma) y(sigma) + alpha sigma (tau - sigma) u(sigma)] dsigma,
  sigma running from the oldest sample (0) to the newest (tau), as a digital filter over the last
  ``window`` + 1 cycles (trapezoid rule) whose weights are normalised so that a constant F is
  recovered exactly. Until the window is full, the one-step estimate is used.

The *effective* green of the last cycle (measured ramp flow / saturation flow x cycle, clipped to
the bounds) is what is fed to the estimator: u is the green the plant actually responded to, and
since GD(k) = u(k-1) - (Delta To / h + K_P e - dTo*/dt) / alpha with the one-step estimate, this is
the controller's anti-windup.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.alinea import AdaptiveSetpoint, SetpointController
from baselines.base import ControllerContext, Measurements, QueueManagement

ESTIMATORS = ("one-step", "algebraic")


@dataclass(frozen=True)
class IpParams:
    """alpha (%/time unit per time unit of green), K_P (1/time unit), the time unit (s), the
    estimator of F and the algebraic estimator's window (cycles)."""

    alpha: float = 30.0
    k_p: float = 0.5
    time_unit_s: float = 60.0
    estimator: str = "one-step"
    window: int = 4

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator: unknown value {self.estimator!r}; valid: {list(ESTIMATORS)}")
        if not (isinstance(self.window, int) and self.window >= 2):
            raise ValueError(f"window must be an integer >= 2 cycles, got {self.window!r}")


def algebraic_weights(window: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Weights (a, b) over samples j = 0 (oldest) .. window (newest) with
    F_hat = -(sum_j a_j y_j + alpha sum_j b_j u_j), exact for y = y0 + F t (+ alpha u0 t, constant u0).

    a_j is proportional to the trapezoid-weighted (tau - 2 sigma_j), b_j to sigma_j (tau - sigma_j);
    normalised so that sum a_j = 0, sum a_j sigma_j = -1 and sum b_j = 1.
    """
    sigma = np.arange(window + 1) * h
    tau = window * h
    c = np.ones(window + 1)
    c[0] = c[-1] = 0.5
    a = (tau - 2.0 * sigma) * c
    b = sigma * (tau - sigma) * c
    a = a / -(a @ sigma)
    b = b / b.sum() if b.sum() > 0 else b
    return a, b


class IntelligentProportional(SetpointController):
    """The iP controller (``ip``) with the adaptive setpoint, per ramp and sub-env."""

    name = "ip"

    def __init__(self, ctx: ControllerContext, params: IpParams = IpParams(),
                 adaptive: AdaptiveSetpoint | None = AdaptiveSetpoint(), queue_management: QueueManagement | None = None):
        super().__init__(ctx, adaptive, queue_management)
        self.params = params
        self.h = ctx.cycle_s / params.time_unit_s
        self.weights = algebraic_weights(params.window, self.h)

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        w = self.params.window + 1
        self.y_hist = np.zeros((n, w, self.ctx.n_ramps))  # oldest first
        self.u_hist = np.zeros((n, w, self.ctx.n_ramps))
        self.count = np.zeros(n, dtype=np.int64)
        self.previous_setpoint = np.zeros((n, self.ctx.n_ramps))

    def _reset_rows(self, rows: np.ndarray) -> None:
        super()._reset_rows(rows)
        self.count[rows] = 0
        self.previous_setpoint[rows] = self.setpoint[rows]

    def estimate_f(self) -> np.ndarray:
        """F_hat per sub-env and ramp from the stored history (%/time unit)."""
        p, h = self.params, self.h
        y, u = self.y_hist, self.u_hist
        one_step = (y[:, -1] - y[:, -2]) / h - p.alpha * u[:, -1]
        if p.estimator == "one-step":
            return one_step
        a, b = self.weights
        algebraic = -(np.einsum("j,njr->nr", a, y) + p.alpha * np.einsum("j,njr->nr", b, u))
        full = (self.count > p.window)[:, None]
        return np.where(full, algebraic, one_step)

    def _greens(self, m: Measurements) -> np.ndarray:
        p, h = self.params, self.h
        unit = p.time_unit_s
        # y_j pairs with the green applied during the cycle that ended at sample j
        self.y_hist[:, :-1] = self.y_hist[:, 1:]
        self.u_hist[:, :-1] = self.u_hist[:, 1:]
        self.y_hist[:, -1] = m.occupancy_pct
        self.u_hist[:, -1] = m.effective_green_s(self.ctx) / unit
        first = self.count == 0
        self.y_hist[first] = m.occupancy_pct[first][:, None, :]  # no history yet: a steady past
        self.count += 1
        setpoint, _ = self._next_setpoint(m)
        d_setpoint = (setpoint - self.previous_setpoint) / h
        self.previous_setpoint = setpoint
        f_hat = self.estimate_f()
        gd = (d_setpoint - f_hat - p.k_p * (m.occupancy_pct - setpoint)) / p.alpha
        return gd * unit
