"""The speed-limit part of an action with the env option ``vsl=True``: one small class per form.

The action then holds the ramps' entries (the ``action`` kind's, :mod:`ramp_env.task.actions`) followed by
one entry per gantry of the network's ``[vsl]`` table (:class:`ramp_env.road.network.SpeedLimits`):

* ``normalized`` (with the normalized, setpoint and residual kinds): Box(-1, 1) mapped linearly onto
  [low_kmh, high_kmh];
* ``kmh`` (with ``seconds``): Box(low_kmh, high_kmh) in km/h;
* ``discrete`` (with ``discrete``): Discrete over the gantry's levels (low, low + step, ..., high;
  1 km/h steps for a continuous range), out-of-range values rejected.

The asked limit then passes :meth:`ramp_env.road.network.SpeedLimits.admissible` (steps, largest change
per cycle) before it is shown; Box entries are clipped.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from gymnasium import spaces

from ramp_env.road.network import SpeedLimits


class LimitForm:
    """How one form turns action entries (n, gantries) into asked limits (km/h), and back."""

    name: ClassVar[str]

    def __init__(self, vsl: SpeedLimits):
        self.vsl, self.n = vsl, len(vsl.gantries)

    def space(self) -> spaces.Space:
        raise NotImplementedError

    def limits_kmh(self, a: np.ndarray) -> np.ndarray:
        """Asked limits (km/h) of finite entries ``a`` (n, gantries); ValueError before any change."""
        raise NotImplementedError

    def from_limits(self, limits_kmh: np.ndarray) -> np.ndarray:
        """The entries asking for ``limits_kmh`` (the inverse, for controllers that think in km/h)."""
        raise NotImplementedError


class NormalizedLimit(LimitForm):
    name = "normalized"

    def space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (self.n,), np.float32)

    def limits_kmh(self, a):
        v = self.vsl
        return v.low_kmh + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (v.high_kmh - v.low_kmh)

    def from_limits(self, limits_kmh):
        v = self.vsl
        x = (np.clip(np.asarray(limits_kmh, float), v.low_kmh, v.high_kmh) - v.low_kmh) / (v.high_kmh - v.low_kmh)
        return (2.0 * x - 1.0).astype(np.float32)


class KmhLimit(LimitForm):
    name = "kmh"

    def space(self) -> spaces.Space:
        return spaces.Box(self.vsl.low_kmh, self.vsl.high_kmh, (self.n,), np.float32)

    def limits_kmh(self, a):
        return np.clip(a, self.vsl.low_kmh, self.vsl.high_kmh)

    def from_limits(self, limits_kmh):
        return np.clip(np.asarray(limits_kmh, float), self.vsl.low_kmh, self.vsl.high_kmh).astype(np.float32)


class DiscreteLimit(LimitForm):
    name = "discrete"

    def __init__(self, vsl: SpeedLimits):
        super().__init__(vsl)
        step = vsl.step_kmh or 1.0
        self.step = step
        self.levels = int(np.floor((vsl.high_kmh - vsl.low_kmh) / step + 1e-9)) + 1

    def space(self) -> spaces.Space:
        return spaces.MultiDiscrete(np.full(self.n, self.levels))

    def limits_kmh(self, a):
        if (a != np.round(a)).any() or (a < 0).any() or (a > self.levels - 1).any():
            raise ValueError(f"the speed-limit entries of a MultiDiscrete action must be integers in [0, {self.levels - 1}]")
        return self.vsl.low_kmh + self.step * a

    def from_limits(self, limits_kmh):
        x = np.round((np.asarray(limits_kmh, float) - self.vsl.low_kmh) / self.step)
        return np.clip(x, 0, self.levels - 1).astype(np.int64)


#: The limit form that goes with each green action kind.
FORM_OF_KIND = {"normalized": NormalizedLimit, "setpoint": NormalizedLimit, "residual": NormalizedLimit,
                "seconds": KmhLimit, "discrete": DiscreteLimit}


def joint_space(greens: spaces.Space, limits: spaces.Space) -> spaces.Space:
    """One space of the ramps' entries followed by the gantries' (Box + Box, MultiDiscrete + MultiDiscrete)."""
    if isinstance(greens, spaces.MultiDiscrete):
        return spaces.MultiDiscrete(np.concatenate([greens.nvec, limits.nvec]))
    return spaces.Box(np.concatenate([greens.low, limits.low]), np.concatenate([greens.high, limits.high]), dtype=np.float32)
