"""``<ramp controller>+mtfc``: mainstream traffic flow control by variable speed limits beside a ramp
controller (env option ``vsl=True``).

MTFC (Carlson, Papamichail, Papageorgiou & Messmer 2010; Carlson, Papamichail & Papageorgiou 2011,
"Local feedback-based mainstream traffic flow control on motorways using variable speed limits",
IEEE T-ITS 12(4)): the speed limits of an application area upstream of a bottleneck act as a
mainstream flow regulator, fed back from the bottleneck's occupancy by an I-type controller,

    b(k) = clip(b(k - 1) + K_I (o* - o_b(k)), b_min, 1),   shown limit = b(k) x highest limit,

o_b the occupancy (%) of the bottleneck's detector (the segment downstream of the gantry's, at its
entry: the merge or the lane drop), o* = ``setpoint_fraction`` x its critical occupancy, b_min =
lowest / highest limit; the env rounds the limit to its steps. The gains here are this project's
choice (not Carlson et al.'s, whose K_I is tuned for their own network and 60 s period):
``k_i_per_pct`` = 0.02 moves the limit by 2.4 km/h (of 120) per cycle and % point of error. The ramp
part is any classical controller (``alinea``, ``hero``, ...), unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from baselines.base import Controller, ControllerContext, Measurements
from ramp_env.task.speed_limit_actions import FORM_OF_KIND


@dataclass(frozen=True)
class MtfcParams:
    """I-gain (per % point of occupancy error per cycle, on b) and the setpoint as a fraction of the
    bottleneck's critical occupancy."""

    k_i_per_pct: float = 0.02
    setpoint_fraction: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 < self.k_i_per_pct <= 1.0):
            raise ValueError(f"mtfc: k_i_per_pct must be in (0, 1], got {self.k_i_per_pct!r}")
        if not (0.5 <= self.setpoint_fraction <= 1.5):
            raise ValueError(f"mtfc: setpoint_fraction must be in [0.5, 1.5], got {self.setpoint_fraction!r}")


class WithMtfc(Controller):
    """A ramp controller (``ramps``) and MTFC on every gantry; :meth:`act` gives the joint action."""

    env_options = {"observation": "rich", "vsl": True}

    def __init__(self, ctx: ControllerContext, ramps: Controller, params: MtfcParams = MtfcParams()):
        if ctx.vsl is None:
            raise ValueError("the +mtfc controllers need the env option vsl=True")
        super().__init__(ctx)
        self.ramps, self.params = ramps, params
        self.name = f"{ramps.name}+mtfc"
        self.form = FORM_OF_KIND[ctx.action](ctx.vsl)
        self.b_min = ctx.vsl.low_kmh / ctx.vsl.high_kmh

    def _allocate(self, n: int) -> None:
        self.b = np.ones((n, len(self.ctx.vsl.gantries)))

    def _reset_rows(self, rows: np.ndarray) -> None:
        self.b[rows] = 1.0

    def reset(self, n: int = 1, mask: np.ndarray | None = None) -> None:
        super().reset(n, mask)
        self.ramps.reset(n, mask)

    def limits_kmh(self, bottleneck_occupancy_pct: np.ndarray) -> np.ndarray:
        """The next cycle's limits (km/h, (n, gantries)) from the bottlenecks' occupancies (%)."""
        p, c = self.params, self.ctx
        err = p.setpoint_fraction * c.gantry_critical_pct - bottleneck_occupancy_pct
        self.b = np.clip(self.b + p.k_i_per_pct * err, self.b_min, 1.0)
        return self.b * c.vsl.high_kmh

    def act(self, info: Mapping[str, Any]) -> np.ndarray:
        occ = np.atleast_2d(np.asarray(info["occupancy_pct"], dtype=float))
        if self.n != occ.shape[0]:
            self.reset(occ.shape[0])
        greens = self.ctx.action_from_green(self.ramps.greens(Measurements.from_info(info, self.ctx)))
        limits = self.form.from_limits(self.limits_kmh(occ[:, self.ctx.gantry_bottleneck]))
        joint = np.concatenate([greens, limits.astype(greens.dtype)], axis=1)
        return joint[0] if np.ndim(info["queue_veh"]) == 1 else joint

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        raise ValueError(f"{self.name} acts from the env's info (act): its bottleneck occupancies are segments' "
                         "detectors the ramp controllers' observation reader does not pick")
