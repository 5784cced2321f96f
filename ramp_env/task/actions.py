"""Action types: how an env action becomes the green times (s) of the next cycle, one class per kind.

Each kind owns its space, its decoding (``greens``: a batch (n, ramps) of finite numbers -> greens,
raising ``ValueError`` before anything changes) and, for controllers that think in seconds, the
inverse (``from_greens``). The env option ``action`` is a kind's name or a dict ``{"type": name,
**params}`` of its parameters (a frozen dataclass, unknown names rejected).

* ``normalized`` (default): Box(-1, 1) per ramp, mapped linearly onto [15, 29] s.
* ``seconds``: Box(15, 29) s per ramp.
* ``discrete``: MultiDiscrete, green = 15 s + action (1 s steps); out-of-range values are rejected.
* ``setpoint``: Box(-1, 1) per ramp, mapped onto an occupancy setpoint in [low_fraction,
  high_fraction] x the critical occupancy of the ramp's measurement segment, tracked by an ALINEA
  inside the env (K_I = 1 s/%, effective-green anti-windup: :mod:`ramp_env.task.local_control`).
* ``residual``: Box(-1, 1) per ramp, x ``max_correction_s``, added to the green of the paper's
  ALINEA (adaptive setpoint, or ``base="alinea-critical"``) that the env runs per ramp.

Box actions outside their bounds are clipped.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Mapping

import numpy as np
from gymnasium import spaces
from numba import njit

from ramp_env.task.local_control import AdaptiveSetpoint, alinea_green_s, effective_green_s
from ramp_env.task.task_view import TaskView



@dataclass(frozen=True)
class NoParams:
    """The kind has no parameters."""


@dataclass(frozen=True)
class SetpointParams:
    """Setpoint range as fractions of the critical occupancy, and the inner ALINEA's K_I (s/%)."""

    low_fraction: float = 0.6
    high_fraction: float = 1.1
    k_i_s_per_pct: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 < self.low_fraction < self.high_fraction <= 3.0):
            raise ValueError(f"setpoint: need 0 < low_fraction < high_fraction <= 3, got {self.low_fraction}, {self.high_fraction}")
        if not (0.0 < self.k_i_s_per_pct <= 10.0):
            raise ValueError(f"setpoint: k_i_s_per_pct must be in (0, 10], got {self.k_i_s_per_pct!r}")


RESIDUAL_BASES = ("alinea", "alinea-critical")


@dataclass(frozen=True)
class ResidualParams:
    """Largest correction (s) added to the base ALINEA's green; the base (adaptive or critical
    setpoint) and its K_I (s/%)."""

    max_correction_s: float = 5.0
    base: str = "alinea"
    k_i_s_per_pct: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 < self.max_correction_s <= 14.0):
            raise ValueError(f"residual: max_correction_s must be in (0, 14] s, got {self.max_correction_s!r}")
        if self.base not in RESIDUAL_BASES:
            raise ValueError(f"residual: unknown base {self.base!r}; valid: {list(RESIDUAL_BASES)}")


class ActionType(ABC):
    """One kind of action: its space, its decoding into greens (s), and the inverse."""

    name: ClassVar[str]
    params_class: ClassVar[type] = NoParams

    def __init__(self, task: TaskView, params: Any):
        self.task, self.params = task, params
        self.lo, self.hi = task.green_min, task.green_max

    @abstractmethod
    def space(self) -> spaces.Space:
        """The action space of one env."""

    @abstractmethod
    def greens(self, actions: np.ndarray) -> np.ndarray:
        """Greens (s), (n, ramps), from finite actions (n, ramps) (a float64 array of the caller's that
        the kind may overwrite); ValueError before any change."""

    @classmethod
    def from_greens(cls, green_s, green_min_s: float, green_max_s: float) -> np.ndarray:
        """The actions asking for ``green_s`` (s) under bounds [green_min_s, green_max_s]: the inverse
        of :meth:`greens`, for controllers that think in seconds; only kinds that set greens have one."""
        raise ValueError(f"action kind {cls.name!r} does not set greens directly; controllers that think in "
                         f"seconds need one of {[k for k, c in ACTION_TYPES.items() if c.sets_greens]}")

    sets_greens: ClassVar[bool] = True

    def reset(self, idx: np.ndarray) -> None:
        """New episodes in slots ``idx`` (stateful kinds)."""

    def commit(self) -> None:
        """The greens of the last :meth:`greens` call are being applied (stateful kinds advance)."""


class _LinearGreen(ActionType):
    """Greens linear in a clipped Box action: green = scale * clip(a, low, high) + offset."""

    @staticmethod
    def _map(lo: float, hi: float) -> tuple[float, float, float, float]:
        """(low, high, scale, offset) of the action for green bounds [lo, hi]."""
        raise NotImplementedError

    def __init__(self, task: TaskView, params: Any):
        super().__init__(task, params)
        self._linear = self._map(self.lo, self.hi)

    def greens(self, actions: np.ndarray) -> np.ndarray:
        _clip_affine(actions, *self._linear)  # in place: the task's own float64 copy
        return actions

    @classmethod
    def from_greens(cls, green_s, green_min_s: float, green_max_s: float) -> np.ndarray:
        _, _, scale, offset = cls._map(green_min_s, green_max_s)
        g = np.clip(np.asarray(green_s, dtype=float), green_min_s, green_max_s)
        return ((g - offset) / scale).astype(np.float32)


@njit(cache=True, nogil=True)
def _clip_affine(a, low, high, scale, offset):  # pragma: no cover - compiled by numba
    """In place, ``a`` 2-D: a <- scale * clip(a, low, high) + offset (one compiled pass instead of four ufuncs)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = max(min(a[i, j], high), low) * scale + offset


class NormalizedGreen(_LinearGreen):
    """Box(-1, 1) per ramp, mapped linearly onto the green bounds [15, 29] s (the default kind)."""

    name = "normalized"

    def space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (self.task.n_ramps,), np.float32)

    @staticmethod
    def _map(lo, hi):
        half = (hi - lo) / 2.0
        return -1.0, 1.0, half, lo + half


class SecondsGreen(_LinearGreen):
    """Box(15, 29) per ramp: the green time itself, in s."""

    name = "seconds"

    def space(self) -> spaces.Space:
        return spaces.Box(self.lo, self.hi, (self.task.n_ramps,), np.float32)

    @staticmethod
    def _map(lo, hi):
        return lo, hi, 1.0, 0.0


class DiscreteGreen(ActionType):
    """MultiDiscrete(15) per ramp: green = 15 s + action, in 1 s steps; out-of-range values raise."""

    name = "discrete"

    def space(self) -> spaces.Space:
        return spaces.MultiDiscrete(np.full(self.task.n_ramps, int(self.hi - self.lo) + 1))

    def greens(self, actions: np.ndarray) -> np.ndarray:
        n = int(self.hi - self.lo)
        if (actions != np.round(actions)).any():
            raise ValueError("a MultiDiscrete action must hold integers")
        if (actions < 0).any() or (actions > n).any():
            raise ValueError(f"a MultiDiscrete action must hold integers in [0, {n}], got {actions.min():g}..{actions.max():g}")
        return actions + self.lo

    @classmethod
    def from_greens(cls, green_s, green_min_s: float, green_max_s: float) -> np.ndarray:
        return np.round(np.clip(np.asarray(green_s, dtype=float), green_min_s, green_max_s) - green_min_s).astype(np.int64)


class _InnerAlinea(ActionType):
    """Kinds that run an ALINEA per ramp on the task's measurements of the last cycle."""

    sets_greens = False

    def _measured(self) -> tuple[np.ndarray, np.ndarray]:
        """(occupancy %, effective green s) per slot and ramp, from the last cycle."""
        t = self.task
        occ = t.measured.occupancy_pct[:, t.ramp_segment]
        g_eff = effective_green_s(t.measured.ramp_flow_vehph, t.ramp_saturation_vehph, t.cycle_s, self.lo, self.hi)
        return occ, g_eff

    def space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (self.task.n_ramps,), np.float32)


class OccupancySetpoint(_InnerAlinea):
    """Box(-1, 1) per ramp, mapped onto an occupancy setpoint in [low_fraction, high_fraction] x critical
    occupancy (%) that an ALINEA inside the env tracks."""

    name = "setpoint"
    params_class = SetpointParams

    def setpoint_pct(self, actions: np.ndarray) -> np.ndarray:
        """Setpoints (%) of (clipped) actions in [-1, 1]."""
        p = self.params
        frac = p.low_fraction + (np.clip(actions, -1.0, 1.0) + 1.0) * 0.5 * (p.high_fraction - p.low_fraction)
        return frac * self.task.ramp_critical_pct

    def greens(self, actions: np.ndarray) -> np.ndarray:
        occ, g_eff = self._measured()
        return np.clip(alinea_green_s(g_eff, self.setpoint_pct(actions), occ, self.params.k_i_s_per_pct), self.lo, self.hi)


class AlineaResidual(_InnerAlinea):
    """Box(-1, 1) per ramp, x max_correction_s (s), added to the green of the paper's ALINEA running
    inside the env."""

    name = "residual"
    params_class = ResidualParams

    def __init__(self, task: TaskView, params: ResidualParams):
        super().__init__(task, params)
        self.rule = AdaptiveSetpoint() if params.base == "alinea" else None
        self.setpoint = np.repeat(task.ramp_critical_pct[None], task.n, axis=0)
        self._next: np.ndarray | None = None

    def reset(self, idx: np.ndarray) -> None:
        self.setpoint[idx] = self.task.ramp_critical_pct
        self._next = None

    def greens(self, actions: np.ndarray) -> np.ndarray:
        t = self.task
        occ, g_eff = self._measured()
        base = alinea_green_s(g_eff, self.setpoint, occ, self.params.k_i_s_per_pct)
        if self.rule is not None:  # the setpoint of the next cycle (applied by commit)
            self._next = self.rule.update(self.setpoint, t.measured.speed_kmh[:, t.ramp_segment], t.ramp_free_speed_kmh, t.ramp_critical_pct)
        corr = np.clip(actions, -1.0, 1.0) * self.params.max_correction_s
        return np.clip(base + corr, self.lo, self.hi)

    def commit(self) -> None:
        if self._next is not None:
            self.setpoint = self._next
            self._next = None


ACTION_TYPES: dict[str, type[ActionType]] = {c.name: c for c in (NormalizedGreen, SecondsGreen, DiscreteGreen,
                                                                  OccupancySetpoint, AlineaResidual)}


def parse_action(spec: str | Mapping[str, Any]) -> tuple[type[ActionType], Any]:
    """(kind, its parameters) of an ``action`` option: a name or ``{"type": name, **params}``."""
    if isinstance(spec, str):
        kind, kw = spec, {}
    elif isinstance(spec, Mapping) and "type" in spec:
        kind, kw = spec["type"], {k: v for k, v in spec.items() if k != "type"}
    else:
        raise ValueError(f"action must be a kind's name or a dict with 'type'; got {spec!r}")
    if kind not in ACTION_TYPES:
        raise ValueError(f"action: unknown value {kind!r}; valid: {list(ACTION_TYPES)}")
    cls = ACTION_TYPES[kind]
    valid = [f.name for f in fields(cls.params_class)]
    unknown = sorted(set(kw) - set(valid))
    if unknown:
        raise ValueError(f"action {kind!r}: unknown parameter(s) {unknown}; valid: {valid}")
    return cls, cls.params_class(**kw)
