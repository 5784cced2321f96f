"""The ramp signals' timing: the one source of the cycle, the green bounds and the saturation flow
that the plants, the sizing rules, the controllers, the planners and the CLI read.

The paper's figures: a 40 s cycle, greens of 15-29 s, 1800 veh/h per ramp lane during green.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real


@dataclass(frozen=True)
class SignalConfig:
    """Fixed-cycle ramp signals: ``cycle_s`` (s), greens within [``green_min_s``, ``green_max_s``] (s),
    ``saturation_flow_vehph_per_lane`` (veh/h per lane, the default of every on-ramp)."""

    cycle_s: float = 40.0
    green_min_s: float = 15.0
    green_max_s: float = 29.0
    saturation_flow_vehph_per_lane: float = 1800.0

    def __post_init__(self) -> None:
        _range("cycle_s", self.cycle_s, 10.0, 600.0)
        _range("green_min_s", self.green_min_s, 0.0, self.cycle_s)
        _range("green_max_s", self.green_max_s, self.green_min_s, self.cycle_s)
        _range("saturation_flow_vehph_per_lane", self.saturation_flow_vehph_per_lane, 500.0, 2500.0)


def _range(name: str, value, low: float, high: float) -> None:
    if not (isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value) and low <= value <= high):
        raise ValueError(f"signal.{name} must be in [{low}, {high}], got {value!r}")


#: The paper's signals (every module's default).
SIGNAL = SignalConfig()
