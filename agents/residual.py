"""Residual agents: PPO adds a bounded correction to a classical controller's green (residual
policy learning: Silver, Allen, Tenenbaum & Kaelbling 2018, arXiv:1812.06298; Johannink et al. 2019,
ICRA).

Each cycle the base controller (``hero-tuned`` by default, any of :data:`baselines.CONTROLLERS`
without speed limits) computes its greens g_b (s) from the field measurements it always reads
(:meth:`baselines.Measurements.from_info`); the agent sees its observation with g_b appended, as
(g_b - g_min) / (g_max - g_min) per ramp, and answers a in [-1, 1] per ramp; the green applied is
clip(g_b + a x ``max_correction_s``, g_min, g_max). With a = 0 the agent *is* the base controller,
bit for bit (tested), so training starts from the best classical practice rather than from scratch.

:class:`ResidualCore` holds that arithmetic once; :class:`agents.residual_vec_env.ResidualVecEnv` (an SB3 ``VecEnvWrapper``
over :class:`ramp_env.envs.sb3_vec_env.RampMeteringVecEnv` with ``action="seconds"``) trains on it and
:class:`ResidualActor` runs a saved model on the harness's vector env with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
from gymnasium import spaces

from baselines import CONTROLLERS, ControllerContext, Measurements, make_controller

#: The env action kind under a residual agent: the greens themselves (s).
BASE_ACTION = "seconds"


@dataclass(frozen=True)
class ResidualSpec:
    """The base controller (a name of :data:`baselines.CONTROLLERS` without ``+mtfc``) and the
    largest correction (s) the agent adds to its green: 7 s, half the paper's 15-29 s range, so
    that from the middle of the range every green is reachable."""

    base: str = "hero-tuned"
    max_correction_s: float = 7.0

    def __post_init__(self) -> None:
        valid = [c for c in CONTROLLERS if not c.endswith("+mtfc")]
        if self.base not in valid:
            raise ValueError(f"residual base: unknown controller {self.base!r}; valid: {valid}")
        if not (isinstance(self.max_correction_s, (int, float)) and math.isfinite(self.max_correction_s)
                and 0.0 < self.max_correction_s <= 14.0):
            raise ValueError(f"residual max_correction_s must be in (0, 14] s, got {self.max_correction_s!r}")


class ResidualCore:
    """The base controller of ``spec`` over ``n`` episodes of the env described by ``ctx``: its
    greens for the coming cycle (:meth:`propose`), the agent's observation (:meth:`observation`)
    and the env actions of a correction (:meth:`actions`)."""

    def __init__(self, spec: ResidualSpec, ctx: ControllerContext, n: int):
        if ctx.vsl is not None:
            raise ValueError("a residual agent corrects ramp greens only: make the env without the option vsl")
        if ctx.action != BASE_ACTION:
            raise ValueError(f"a residual agent sets greens through action={BASE_ACTION!r}, the env has {ctx.action!r}")
        self.spec, self.ctx = spec, ctx
        self.controller = make_controller(spec.base, ctx)
        self.controller.reset(n)
        self.base_s = np.full((n, ctx.n_ramps), ctx.green_max_s)

    def observation_space(self, space: spaces.Box) -> spaces.Box:
        """The env's observation space with one entry per ramp, in [0, 1], appended."""
        extra = np.zeros(self.ctx.n_ramps, space.dtype)
        return spaces.Box(np.concatenate([space.low, extra]), np.concatenate([space.high, extra + 1]), dtype=space.dtype)

    def propose(self, info: Mapping[str, Any], restart: np.ndarray | None = None) -> None:
        """The base controller's greens (s) for the cycle to come, from the env's info arrays of the
        cycle just measured; ``restart``: episodes that begin now (their controller state reset)."""
        if restart is not None and np.any(restart):
            self.controller.reset(self.controller.n, np.asarray(restart, dtype=bool))
        self.base_s = self.controller.greens(Measurements.from_info(info, self.ctx))

    def observation(self, obs: np.ndarray, rows: Any = slice(None)) -> np.ndarray:
        """``obs`` (episodes ``rows``, entries) with their proposed greens appended, scaled onto [0, 1]."""
        lo, hi = self.ctx.green_min_s, self.ctx.green_max_s
        return np.concatenate([obs, ((self.base_s[rows] - lo) / (hi - lo)).astype(obs.dtype)], axis=1)

    def actions(self, correction: np.ndarray) -> np.ndarray:
        """Env actions (greens, s) of the agent's ``correction`` (n, ramps) in [-1, 1] (clipped);
        ValueError naming the problem for a wrong shape or NaN/inf, nothing changed."""
        a = np.asarray(correction, dtype=float)
        if a.shape != self.base_s.shape:
            raise ValueError(f"residual action has shape {a.shape}; expected {self.base_s.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("residual action holds NaN or inf")
        return self.ctx.action_from_green(self.base_s + np.clip(a, -1.0, 1.0) * self.spec.max_correction_s)


class ResidualActor:
    """A saved residual model on the harness's vector env (``action="seconds"``): the base
    controller reads the step's info, the model its normalised observation with the proposal."""

    setpoint = None

    def __init__(self, model, normalize: Callable[[np.ndarray], np.ndarray], venv, spec: ResidualSpec):
        from agents.inference import predict_rows  # torch loads with a model, not with this module

        self.model, self.normalize, self.predict = model, normalize, predict_rows
        self.core = ResidualCore(spec, ControllerContext.from_env(venv), venv.num_envs)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        self.core.propose(info)
        correction, _ = self.predict(self.model, self.normalize(self.core.observation(obs)))
        return self.core.actions(correction)
