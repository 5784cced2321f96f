"""The local ramp-metering laws the env runs inside its ``setpoint`` and ``residual`` action kinds,
and that the ALINEA baselines call, so both compute the same greens.

* ALINEA (Papageorgiou et al. 1991) in its standard form, with green times: g(k) = g_eff(k-1)
  + K_I (To* - To(k)), g_eff the *effective* green of the last cycle (measured ramp flow /
  saturation flow x cycle, clipped to the bounds): the anti-windup.
* The paper's adaptive setpoint (after Abouaissa et al.): To* rises by 0.15 % per cycle while the
  speed is within 10 km/h of free flow, else falls by 0.3 %, within [0.5, 1.5] x critical.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def effective_green_s(ramp_flow_vehph, saturation_vehph, cycle_s: float, green_min_s: float, green_max_s: float) -> np.ndarray:
    """The green a ramp actually used (s): measured flow / saturation flow x cycle, clipped to the bounds."""
    return np.clip(np.asarray(ramp_flow_vehph) / saturation_vehph * cycle_s, green_min_s, green_max_s)


def alinea_green_s(previous_s, setpoint_pct, occupancy_pct, k_i_s_per_pct: float) -> np.ndarray:
    """ALINEA's update (s): previous green + K_I (To* - To); the caller clips it to the bounds."""
    return previous_s + k_i_s_per_pct * (np.asarray(setpoint_pct) - occupancy_pct)


@dataclass(frozen=True)
class AdaptiveSetpoint:
    """The paper's setpoint rule: per cycle, To*(k+1) = To*(k) + delta_plus if V > V_free -
    threshold_kmh, else To*(k) - delta_minus, kept within [low_fraction, high_fraction] x the
    critical occupancy (the paper gives no bounds: an assumption). Starts at critical."""

    delta_plus_pct: float = 0.15
    delta_minus_pct: float = 0.3
    threshold_kmh: float = 10.0
    low_fraction: float = 0.5
    high_fraction: float = 1.5

    def update(self, setpoint_pct: np.ndarray, speed_kmh: np.ndarray, free_speed_kmh: np.ndarray,
               critical_pct: np.ndarray) -> np.ndarray:
        """The next setpoints (%) from the current ones and the measured speeds (km/h)."""
        fluid = speed_kmh > free_speed_kmh - self.threshold_kmh
        new = np.where(fluid, setpoint_pct + self.delta_plus_pct, setpoint_pct - self.delta_minus_pct)
        return np.clip(new, self.low_fraction * critical_pct, self.high_fraction * critical_pct)
