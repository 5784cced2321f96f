"""Open-loop references: no metering (signals dark) and fixed-time metering."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.base import Controller, ControllerContext, Measurements, QueueManagement


class NoMetering(Controller):
    """Signals dark: the env must run with ``metering=False`` (``env_options``); ramps discharge
    freely. The greens it returns (the maximum) are ignored by such an env."""

    name = "no-metering"
    env_options = {"observation": "rich", "metering": False}

    def _greens(self, m: Measurements) -> np.ndarray:
        return np.full_like(m.occupancy_pct, self.ctx.green_max_s)


@dataclass(frozen=True)
class FixedTimeParams:
    """``green_s``: constant green per 40 s cycle (s), mid-range by default."""

    green_s: float = 22.0


class FixedTime(Controller):
    """Constant green time on every ramp, whatever the traffic."""

    name = "fixed-time"

    def __init__(self, ctx: ControllerContext, params: FixedTimeParams = FixedTimeParams(),
                 queue_management: QueueManagement | None = None):
        super().__init__(ctx, queue_management)
        self.params = params

    def _greens(self, m: Measurements) -> np.ndarray:
        return np.full_like(m.occupancy_pct, self.params.green_s)
