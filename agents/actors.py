"""The actors the harness's policies build for a batch of episodes (``act(observations, infos) ->
actions``): a classical controller on the field measurements, a trained model on the observation,
and the privileged ones, which read the simulator and return greens (s): the model-based planners
``mpc`` (causal) and ``oracle`` (a plan in hindsight, non-causal), and the replay of a plan.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, Callable, Sequence

import numpy as np

from agents.rollout import Policy, RunSpec, run_policy
from baselines import MTFC_BASES, ControllerContext, env_options, make_controller
from baselines.mpc import ModelPredictiveControl, MpcParams
from baselines.oracle import OracleParams, plan_task
from baselines.tuned import TUNED, is_available
from ramp_env.task.actions import OccupancySetpoint
from ramp_env.task.config import EnvConfig
from ramp_env.envs.vector_env import RampMeteringVectorEnv

#: The classical (causal, field-measurement) controllers the oracle warm-starts from; the tuned
#: ones where their parameters ship for the env's traffic context (its task).
CLASSICAL = ("no-metering", "fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "hero", *TUNED)
#: The classical controllers with speed limits (env option vsl), warm starts of the oracle with vsl.
MTFC_CONTROLLERS = tuple(f"{b}+mtfc" for b in MTFC_BASES)


class ControllerActor:
    """A classical controller acting from the env's info (field measurements); ``kwargs`` go to
    :func:`baselines.make_controller` (e.g. ``params``)."""

    def __init__(self, name: str, venv: RampMeteringVectorEnv, **kwargs: Any):
        self.controller = make_controller(name, ControllerContext.from_env(venv), **kwargs)
        self.controller.reset(venv.num_envs)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.controller.act(info)

    @property
    def setpoint(self) -> np.ndarray | None:
        """The controller's current setpoints (%), if it has any."""
        sp = getattr(self.controller, "setpoint", None)
        return None if sp is None else sp.copy()


def controller_policy(name: str, **kwargs: Any) -> Policy:
    """The classical controller ``name`` as a policy; ``kwargs`` go to its constructor (``params``, ...)."""
    return Policy(name, env_options(name), lambda venv, seeds: ControllerActor(name, venv, **kwargs))


class PpoActor:
    """A trained PPO model acting on the (normalised) observation, deterministically; where its
    action is an occupancy setpoint, ``chosen_setpoint`` holds the setpoints (%) of its last action."""

    setpoint = None

    def __init__(self, model, normalize: Callable[[np.ndarray], np.ndarray], action_type=None, n_ramps: int | None = None):
        from agents.inference import predict_rows  # torch loads with a model, not with this module

        self.model, self.normalize, self.predict = model, normalize, predict_rows
        self.to_setpoint = action_type.setpoint_pct if isinstance(action_type, OccupancySetpoint) else None
        self.n_ramps = n_ramps
        self.chosen_setpoint: np.ndarray | None = None
        self.state, self.starts = None, None

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        # a recurrent model (sb3-contrib) carries its LSTM state; every episode of the batch starts together
        action, self.state = self.predict(self.model, self.normalize(obs), self.state, self.starts)
        self.starts = np.zeros(obs.shape[0], dtype=bool)
        if self.to_setpoint is not None:  # the ramps' entries (with vsl the gantries' follow)
            self.chosen_setpoint = self.to_setpoint(action[..., :self.n_ramps])
        return action


class MpcActor:
    """:class:`baselines.mpc.ModelPredictiveControl` on the env's simulator; returns greens (s)."""

    setpoint = None

    def __init__(self, venv: RampMeteringVectorEnv, seeds: Sequence[int], params: MpcParams = MpcParams()):
        self.mpc = ModelPredictiveControl(venv.task, params, day_keys=seeds)
        self.task = venv.task

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        greens = self.mpc.greens()
        if self.task.speed_limits is not None:  # with vsl: the planned limits beside the greens
            self.task.ask_speed_limits(self.mpc.speed_limits())
        return greens


class OracleActor:
    """Plans every day of the batch in hindsight (:func:`baselines.oracle.plan_days`), warm-started
    from the realised greens of every classical controller (:data:`CLASSICAL`) on the same days,
    then replays the best greens (s). With ``vsl``: greens and limits, warm-started also from the
    ``+mtfc`` controllers and from the metering-only optimum (planned first, no limit shown)."""

    setpoint = None

    def __init__(self, venv: RampMeteringVectorEnv, seeds: Sequence[int], params: OracleParams = OracleParams()):
        task = venv.task
        options = {f.name: getattr(venv.config, f.name) for f in fields(EnvConfig)}
        ctx = ControllerContext.from_env(venv)
        warm, warm_limits = {}, {}
        # with vsl: the ramp controllers show no limit, the +mtfc ones theirs
        for name in (*CLASSICAL, *(MTFC_CONTROLLERS if task.speed_limits is not None else ())):
            if name in TUNED and not is_available(name.removesuffix("-tuned"), ctx.context):
                continue
            _, trace = run_policy(controller_policy(name), RunSpec(options), seeds, trace=True)
            warm[name] = np.swapaxes(trace["green_s"], 0, 1)
            if "speed_limit_kmh" in trace:
                warm_limits[name] = np.swapaxes(trace["speed_limit_kmh"], 0, 1)
        self.result = plan_task(task, warm, params, day_keys=seeds, warm_limits=warm_limits)
        self.replay = ReplayActor(venv, plan_of(self.result))

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.replay.act(obs, info)


#: The arrays of a plan (days, cycles, ...): greens (s) per ramp, and with speed limits, km/h per gantry.
PLAN_KEYS = ("green_s", "speed_limit_kmh")


class ReplayActor:
    """Replays a plan (:data:`PLAN_KEYS` -> (days, cycles, ...)), one day per sub-env (a privileged actor)."""

    setpoint = None

    def __init__(self, venv: RampMeteringVectorEnv, plan: dict[str, np.ndarray]):
        if plan["green_s"].shape[0] != venv.num_envs:
            raise ValueError(f"replay: greens for {plan['green_s'].shape[0]} days, env of {venv.num_envs}")
        if ("speed_limit_kmh" in plan) != (venv.task.speed_limits is not None):
            raise ValueError("replay: a plan with speed limits needs the env option vsl=True, and one without it vsl=False")
        self.task, self.plan = venv.task, plan

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        rows, k = np.arange(self.task.n), self.task.cycle_index
        if "speed_limit_kmh" in self.plan:
            self.task.ask_speed_limits(self.plan["speed_limit_kmh"][rows, k])
        return self.plan["green_s"][rows, k]


def plan_of(result) -> dict[str, np.ndarray]:
    """The plan (:data:`PLAN_KEYS`) of an :class:`baselines.oracle.OracleResult`."""
    return {"green_s": result.greens_s, **({"speed_limit_kmh": result.limits_kmh} if result.limits_kmh is not None else {})}
