"""The benchmark harness: policies x scenarios (or suite tasks) x seeds -> run records -> summary tables.

Policies are controller names (:data:`baselines.CONTROLLERS`), the model-based planners ``mpc``
(causal, privileged: it reads the simulator state) and ``oracle`` (the best plan found in hindsight, not an optimum: it knows
the day in advance, non-causal), the registered agents (:func:`register`, :func:`agent_kinds`:
this project's are in :mod:`agents.shipped_agents`), an outside method (``PKG.MODULE:FACTORY``:
:func:`callable_policy`), or a path to a saved model folder (:func:`model_policy`). Every policy
runs on the native vector env, one batch of all seeds per (policy, scenario); seed s is the demand
day ``env.reset(seed=s)`` gives. A suite task
(:data:`ramp_env.suite.TASKS`) runs with :func:`run_task`: its env options, and its name in the records.

Record keys (one run): ``policy``, ``scenario``, ``task`` (the suite task's name; only in runs by
task), ``seed``, ``tts`` (veh h), ``ttd`` (veh km),
``mean_speed`` (km/h), ``tts_mainline``, ``tts_ramps``, ``tts_origin`` (veh h), ``max_queue``
(veh, largest over ramps), ``max_queue_<ramp>`` (veh), ``time_above_storage`` (h, summed over
ramps), ``excess`` (veh h of queue above storage), ``throughput`` (veh), ``breakdowns``,
``broken_h`` (bottleneck-hours broken), ``causal`` (False for the oracle). KPIs are those of
:mod:`ramp_env.kpis`.
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from agents import files
from agents.inference import predict_rows
from agents.model_folder import load_trained, read_meta
from baselines import CONTROLLERS, MTFC_BASES, ControllerContext, env_options, make_controller
from baselines.mpc import ModelPredictiveControl, MpcParams
from baselines.oracle import OracleParams, plan_task
from baselines.tuned import TUNED, is_available
from ramp_env.actions import OccupancySetpoint
from ramp_env.dynamics import Simulator
from ramp_env.suite import ACTUATOR_OPTIONS, AGENT_OPTIONS, TASKS, Task, context_key, get_task, task_of
from ramp_env.task import EnvConfig
from ramp_env.vector_env import RampMeteringVectorEnv

#: Metrics summarised in tables, with their units.
METRICS = {"tts": "veh h", "ttd": "veh km", "mean_speed": "km/h", "max_queue": "veh", "time_above_storage": "h"}
#: The baseline every gain is relative to (paired over the same days).
BASELINE = "no-metering"
#: The classical (causal, field-measurement) controllers the oracle warm-starts from; the tuned
#: ones where their parameters ship for the env's traffic context (its task).
CLASSICAL = ("no-metering", "fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "hero", *TUNED)
#: The model-based planners, names every policy list accepts.
PLANNERS = ("mpc", "oracle")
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


class PpoActor:
    """A trained PPO model acting on the (normalised) observation, deterministically; where its
    action is an occupancy setpoint, ``chosen_setpoint`` holds the setpoints (%) of its last action."""

    setpoint = None

    def __init__(self, model, normalize: Callable[[np.ndarray], np.ndarray], action_type=None, n_ramps: int | None = None):
        self.model, self.normalize = model, normalize
        self.to_setpoint = action_type.setpoint_pct if isinstance(action_type, OccupancySetpoint) else None
        self.n_ramps = n_ramps
        self.chosen_setpoint: np.ndarray | None = None
        self.state, self.starts = None, None

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        # a recurrent model (sb3-contrib) carries its LSTM state; every episode of the batch starts together
        action, self.state = predict_rows(self.model, self.normalize(obs), self.state, self.starts)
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
            _, trace = run_policy(resolve_policy(name, options["scenario"]), options["scenario"], seeds, trace=True,
                                  env_overrides=options)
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


@dataclass
class Policy:
    """A named policy: the env options it needs, and how to build its actor for a vector env whose
    episodes were just reset with ``seeds``. ``privileged`` actors return greens (s) and step the
    env with :meth:`RampMeteringVectorEnv.step_greens`; ``causal`` is False for the oracle;
    ``check(venv)`` says why it cannot run on an env (None: it can)."""

    name: str
    env_options: dict[str, Any]
    build: Callable[[RampMeteringVectorEnv, Sequence[int]], Any]
    privileged: bool = False
    causal: bool = True
    #: Why the policy cannot run on an env (e.g. a model's spaces), or None: checked before it runs.
    check: Callable[[RampMeteringVectorEnv], str | None] | None = None

    def __post_init__(self) -> None:
        # what the agent sees, does and is paid, and the actuators it drives; never the traffic (a task fixes it)
        allowed = AGENT_OPTIONS | ACTUATOR_OPTIONS
        traffic = sorted(set(self.env_options) - allowed)
        if traffic:
            raise ValueError(f"policy {self.name!r} sets the env option(s) {traffic}: traffic, which the task or "
                             f"scenario fixes; a policy may set only {sorted(allowed)}")


def controller_policy(name: str, **kwargs: Any) -> Policy:
    """The classical controller ``name`` as a policy; ``kwargs`` go to its constructor (``params``, ...)."""
    return Policy(name, env_options(name), lambda venv, seeds: ControllerActor(name, venv, **kwargs))


# ------------------------------------------------------------------ the registry of agent policies
#: What builds a policy's actor: ``build(venv, seeds)`` (:attr:`Policy.build`).
ActorBuild = Callable[[RampMeteringVectorEnv, Sequence[int]], Any]
#: What builds the actor of a trained model from (model, observation normaliser, its folder's
#: ``meta.json``), or None where the model is not the kind's (:attr:`AgentKind.model_actor`).
ModelActor = Callable[[Any, Callable[[np.ndarray], np.ndarray], dict[str, Any]], ActorBuild | None]
#: The module whose import registers this project's own agents; :func:`agent_kinds` imports it at the first look-up.
OWN_AGENTS = "agents.shipped_agents"


def runs_anywhere(scenario: str, task: str | None) -> None:
    """The default :attr:`AgentKind.unavailable`: no reason not to run."""
    return None


@dataclass(frozen=True)
class AgentKind:
    """An agent policy the harness runs by its name (:func:`register`).

    ``policy(scenario, task)`` builds its :class:`Policy` for a run on ``scenario``, or on the suite
    task ``task`` where given (ValueError where it cannot, e.g. no model ships for it);
    ``unavailable(scenario, task)`` says in one line why it does not run there, or None (the
    protocol skips the task with that line: :func:`agents.protocol.score.resolve_on`); ``model_folder(task)``
    is where its shipped model for a task lives (its ``meta.json`` gives the score's training
    note), None for a kind that ships none; ``model_actor(model, normalize, meta)`` builds the actor
    of a trained model whose folder's ``meta.json`` marks it this kind's, and returns None for any
    other (a model folder given by path runs with the first kind that takes it: :func:`model_policy`);
    ``warm_start``: its runs are among the references' warm starts
    (:func:`agents.protocol.references.shipped_policies`) rather than a submission
    (:mod:`agents.protocol.leaderboard`)."""

    name: str
    policy: Callable[[str, str | None], Policy]
    unavailable: Callable[[str, str | None], str | None] = runs_anywhere
    model_folder: Callable[[str], Path] | None = None
    model_actor: ModelActor | None = None
    warm_start: bool = False


_KINDS: dict[str, AgentKind] = {}


def register(kind: AgentKind) -> AgentKind:
    """Make ``kind`` a policy name that :func:`resolve_policy`, the runs and the score
    (:func:`agents.protocol.score.run_scores`) accept in this process, after this project's own agents in
    every list of names; returns ``kind``. An outside method registers from its own code (the
    harness imports nothing of it; the command line knows the shipped names and, with no
    registration, ``PKG.MODULE:FACTORY``: :func:`callable_policy`). ValueError where the name is
    taken (a controller, a planner, a kind registered before) or holds ``:`` (a factory's spec)."""
    taken = policy_names()
    if kind.name in taken or ":" in kind.name:
        raise ValueError(f"register: the policy name {kind.name!r} is taken or holds ':'; taken: {list(taken)}")
    _KINDS[kind.name] = kind
    return kind


def agent_kinds() -> dict[str, AgentKind]:
    """Every registered agent kind by name, in the order registered (this project's own,
    :data:`OWN_AGENTS`, first)."""
    importlib.import_module(OWN_AGENTS)
    return dict(_KINDS)


def policy_names() -> tuple[str, ...]:
    """Every policy name :func:`resolve_policy` knows: the controllers, the planners and the registered agents."""
    return (*CONTROLLERS, *PLANNERS, *agent_kinds())


def resolve_policy(name: str, scenario: str, task: str | None = None) -> Policy:
    """A controller by name, ``mpc``, ``oracle``, a registered agent (:func:`agent_kinds`: its
    policy for ``task`` if given, else for ``scenario``), ``PKG.MODULE:FACTORY`` or a model folder."""
    if name in CONTROLLERS:
        return controller_policy(name)
    if name == "mpc":
        return Policy(name, {}, lambda venv, seeds: MpcActor(venv, seeds), privileged=True)
    if name == "oracle":
        return Policy(name, {}, lambda venv, seeds: OracleActor(venv, seeds), privileged=True, causal=False)
    kinds = agent_kinds()
    if name in kinds:
        return kinds[name].policy(scenario, task)
    if ":" in name:
        return callable_policy(name)
    path = Path(name)
    if path.is_file() and path.suffix == ".zip":
        path = path.parent
    if path.is_dir() and (path / "model.zip").is_file():
        return model_policy(path, str(name))
    if path.is_dir() and (path / "last" / "model.zip").is_file():
        raise ValueError(f"{path}: training incomplete (no model.zip yet): score {path / 'best'} or {path / 'last'}, "
                         f"or finish it with `ramp-env train --resume --out {path}` (and the same options)")
    raise ValueError(f"unknown policy {name!r}: valid are {list(policy_names())}, a model folder (model.zip inside), "
                     "or PKG.MODULE:FACTORY / path/to/file.py:FACTORY (docs/getting_started.md, 'Score your method')")


@dataclass(frozen=True)
class MethodView:
    """What an outside method's factory is given about the env it will act on: the batch size,
    the spaces (one episode's and the batch's), each observation entry (its record and name), the
    static road (:class:`~ramp_env.network.Network`: segments, diagrams, ramps, storage), the signal
    cycle (s) and the episode's length (cycles). Never the simulator: a causal method cannot read
    the day's demand, breakdown flows or incident before they happen."""

    num_envs: int
    single_observation_space: Any
    single_action_space: Any
    observation_space: Any
    action_space: Any
    observation_records: tuple
    observation_layout: tuple[str, ...]
    network: Any
    cycle_s: float
    horizon_cycles: int
    env_options: dict[str, Any]

    @classmethod
    def of(cls, venv: RampMeteringVectorEnv) -> "MethodView":
        task = venv.task
        records = tuple(task.observation_records())
        options = {f.name: getattr(venv.config, f.name) for f in fields(EnvConfig)}
        return cls(venv.num_envs, venv.single_observation_space, venv.single_action_space, venv.observation_space,
                   venv.action_space, records, tuple(e.name for e in records), task.network, float(task.cycle_s),
                   int(task.horizon), {k: v for k, v in options.items() if k in AGENT_OPTIONS | ACTUATOR_OPTIONS})


def callable_policy(spec: str) -> Policy:
    """An outside method as a policy: ``spec`` is ``PKG.MODULE:FACTORY`` (importable) or
    ``path/to/file.py:FACTORY``. ``FACTORY(view)`` gets a :class:`MethodView` of the task's vector
    env (its spaces, observation entries, the static road) and returns an actor with
    ``act(observations, infos) -> actions`` over the batch and, optionally, ``reset(seeds)`` (the
    days about to run). ``FACTORY.env_options`` (a dict, optional) asks for agent-side env options
    (observation, history, action kind: anything else is refused, naming it); the records carry
    ``spec`` as the policy's name."""
    import importlib
    import importlib.util

    target, _, attr = spec.rpartition(":")
    if not target or not attr:
        raise ValueError(f"policy {spec!r}: give PKG.MODULE:FACTORY or path/to/file.py:FACTORY")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_file():
            raise ValueError(f"policy {spec!r}: no file {path}")
        module_spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(module_spec)
        module_spec.loader.exec_module(module)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as err:
            raise ValueError(f"policy {spec!r}: cannot import {target!r} ({err})") from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise ValueError(f"policy {spec!r}: {target} has no callable {attr!r}")
    options = getattr(factory, "env_options", {})
    if not isinstance(options, dict):
        raise ValueError(f"policy {spec!r}: {attr}.env_options must be a dict, got {type(options).__name__}")

    def build(venv: RampMeteringVectorEnv, seeds: Sequence[int]) -> Any:
        actor = factory(MethodView.of(venv))
        if not callable(getattr(actor, "act", None)):
            raise ValueError(f"policy {spec!r}: {attr}(view) returned {type(actor).__name__}, which has no act(observations, infos)")
        if callable(getattr(actor, "reset", None)):
            actor.reset([int(s) for s in seeds])
        return actor

    return Policy(spec, dict(options), build)


def model_policy(path: Path, name: str) -> Policy:
    """The policy ``name`` of the model folder ``path`` (:func:`agents.model_folder.load_trained`): the
    actor of the first registered kind that takes its ``meta.json`` (:attr:`AgentKind.model_actor`),
    else the model acting on the env's observation (:class:`PpoActor`, its spaces checked against the env's)."""
    model, normalize, options = load_trained(path)
    meta = read_meta(path)
    for kind in agent_kinds().values():
        build = kind.model_actor(model, normalize, meta) if kind.model_actor is not None else None
        if build is not None:
            return Policy(name, options, build)
    return Policy(name, options, lambda venv, seeds: PpoActor(model, normalize, venv.task.action_type, venv.task.n_ramps),
                  check=lambda venv: spaces_mismatch(model, venv))


def spaces_mismatch(model, venv: RampMeteringVectorEnv) -> str | None:
    """Why a model's observation or action space does not fit ``venv``'s (shapes), or None."""
    for what, mine, env in (("observation", model.observation_space, venv.single_observation_space),
                            ("action", model.action_space, venv.single_action_space)):
        if getattr(mine, "shape", None) != getattr(env, "shape", None):
            return (f"the model's {what} space has shape {mine.shape}, the env's {env.shape} (a model trained for "
                    f"another task, network or agent options)")
    return None


TRACE_KEYS = ("time_h", "occupancy_pct", "flow_vehph", "speed_kmh", "green_s", "queue_m", "queue_veh",
              "ramp_demand_vehph", "ramp_flow_vehph", "override", "tts")


def run_policy(policy: Policy, scenario: str, seeds: Sequence[int], trace: bool = False,
               env_overrides: dict[str, Any] | None = None, task: str | None = None,
               draws: Sequence[int] | None = None,
               scenario_overrides: Mapping[str, Any] | None = None) -> tuple[list[dict], dict[str, np.ndarray] | None]:
    """Run ``policy`` on ``scenario`` for every seed in one vector env; returns (records, traces).

    ``draws``: one luck draw per seed (the env's reset option ``draw``: the cases are (day, draw)
    pairs, and each record holds its ``draw``); None: every seed's own stream, records without a draw.
    ``scenario_overrides``: the reset option ``scenario`` (fields of the scenario replaced for every
    episode, e.g. ``{"variation": {"noise_source": "luck"}}``), None: the scenario as it is.

    ``trace``: also return per-cycle series, arrays (cycles, seeds, ...) of :data:`TRACE_KEYS`, the
    cell occupancies and, for controllers with one, the setpoints (for the paper's figures).
    ``task``: the suite task these options run, recorded in each record (ValueError if the env
    options, the policy's included, run another traffic context).
    """
    options = {**(env_overrides or {}), **policy.env_options, "scenario": scenario}
    venv = RampMeteringVectorEnv(len(seeds), **options)
    if task is not None and getattr(task_of(venv.config), "name", None) != task:
        raise ValueError(f"task {task!r}: the env options {options} (policy {policy.name!r}'s included) are not "
                         f"the task's {dict(get_task(task).options)}")
    why = policy.check(venv) if policy.check is not None else None
    if why is not None:
        raise ValueError(f"policy {policy.name!r}{f' on task {task!r}' if task else ''}: {why}")
    if draws is not None and len(draws) != len(seeds):
        raise ValueError(f"draws: {len(draws)} draws for {len(seeds)} seeds (one per case)")
    reset_options = {**({} if draws is None else {"draw": [int(d) for d in draws]}),
                     **({"scenario": dict(scenario_overrides)} if scenario_overrides else {})}
    obs, info = venv.reset(seed=[int(s) for s in seeds], options=reset_options or None)
    actor = policy.build(venv, seeds)
    step = venv.step_greens if policy.privileged else venv.step
    series: dict[str, list] = {}
    while True:
        setpoint = getattr(actor, "setpoint", None)  # the setpoints used this cycle (a controller's state before it acts)
        action = actor.act(obs, info)
        if setpoint is None:  # or those an agent chose as its action
            setpoint = getattr(actor, "chosen_setpoint", None)
        obs, _, terminated, truncated, info = step(action)
        if trace:
            for key in (*TRACE_KEYS, "speed_limit_kmh"):
                if key in info:  # speed limits: with vsl only
                    series.setdefault(key, []).append(np.array(info[key]))
            series.setdefault("cell_occupancy_pct", []).append(venv.task.measured.cell_occupancy_pct.copy())
            if setpoint is not None:
                series.setdefault("setpoint_pct", []).append(setpoint)
        if np.any(terminated | truncated):
            assert np.all(terminated | truncated), "all runs share the scenario's horizon"
            break
    records = [_record(policy, scenario, int(s), info["kpis"], i, venv, task) for i, s in enumerate(seeds)]
    if draws is not None:
        for r, d in zip(records, draws):
            r["draw"] = int(d)
    return records, ({k: np.stack(v) for k, v in series.items()} if trace else None)


def run_task(policy: Policy | str, task: Task | str, seeds: Sequence[int], trace: bool = False,
             env_overrides: dict[str, Any] | None = None, draws: Sequence[int] | None = None,
             scenario_overrides: Mapping[str, Any] | None = None) -> tuple[list[dict], dict[str, np.ndarray] | None]:
    """:func:`run_policy` on a suite ``task`` (a :class:`~ramp_env.suite.Task` or its name): its env
    options, with ``env_overrides`` on top (agent-side ones; a traffic option that changes the task
    raises ValueError), the task's name in every record; ``policy``: a :class:`Policy` or a name
    (a registered agent's name finds its model for the task)."""
    task = get_task(task) if isinstance(task, str) else task
    options = task.env_options(**(env_overrides or {}))
    scenario = options.pop("scenario", "nominal")
    if isinstance(policy, str):
        policy = resolve_policy(policy, scenario, task=task.name)
    return run_policy(policy, scenario, seeds, trace=trace, env_overrides=options, task=task.name, draws=draws,
                      scenario_overrides=scenario_overrides)


def _record(policy: Policy, scenario: str, seed: int, ep: dict, i: int, venv: RampMeteringVectorEnv,
            task: str | None = None) -> dict:
    ramps = venv.task.network.ramp_names
    rec = {
        "policy": policy.name, "scenario": scenario, **({"task": task} if task is not None else {}), "seed": seed,
        "causal": policy.causal,
        "tts": float(ep["tts_vehh"][i]), "ttd": float(ep["ttd_vehkm"][i]), "mean_speed": float(ep["mean_speed_kmh"][i]),
        "tts_mainline": float(ep["tts_mainline_vehh"][i]), "tts_ramps": float(ep["tts_ramps_vehh"][i]),
        "tts_origin": float(ep["tts_origin_vehh"][i]),
        "max_queue": max(float(ep["max_queue_veh"][r][i]) for r in ramps),
        "time_above_storage": sum(float(ep["time_above_storage_h"][r][i]) for r in ramps),
        "excess": float(ep["excess_vehh"][i]), "throughput": float(ep["throughput_veh"][i]),
        "breakdowns": int(ep["breakdowns"][i]), "broken_h": float(ep["broken_h"][i]),
    }
    rec.update({f"max_queue_{r}": float(ep["max_queue_veh"][r][i]) for r in ramps})
    return rec


def evaluate(policies: Iterable[str], scenarios: Iterable[str], seeds: Sequence[int],
             progress: Callable[[str], None] | None = None, env_overrides: dict[str, Any] | None = None,
             tasks: Iterable[str] = ()) -> list[dict]:
    """Every policy on every scenario and every suite task in ``tasks`` (names), on every seed (env
    options ``env_overrides`` for all); one record per run."""
    records: list[dict] = []
    for scenario in scenarios:
        for name in policies:
            if progress:
                progress(f"{name} on {scenario}")
            records += run_policy(resolve_policy(name, scenario), scenario, seeds, env_overrides=env_overrides)[0]
    for task in tasks:
        for name in policies:
            if progress:
                progress(f"{name} on task {task}")
            records += run_task(name, task, seeds, env_overrides=env_overrides)[0]
    return records


def check_scenario(scenario: str, overrides: dict[str, Any]) -> str:
    """Fail fast, with the loaders' messages, on a scenario or network that does not load or fit;
    returns ``scenario``."""
    cfg = EnvConfig(scenario=scenario, **overrides)
    net, scen = cfg.network_and_scenario()
    Simulator(net, scen, cfg.sim_config(), n=1)  # checks the fit (ramps, lane changes, horizon, CFL)
    return scenario


def run_env_options(task: str | None, given: dict[str, Any]) -> dict[str, Any]:
    """The env options of a run, ``scenario`` included: those of the suite task ``task`` with the
    ``given`` options (None = not given) on top; ValueError where a given option contradicts the
    task's. Without a task: the given options on the nominal scenario."""
    given = {k: v for k, v in given.items() if v is not None}
    if task is None:
        return {"scenario": "nominal", **given}
    found = get_task(task)
    default = EnvConfig()
    for key, value in given.items():
        theirs = found.options.get(key, getattr(default, key))
        if value != theirs:
            flag = "--" + key.replace("_", "-")
            raise ValueError(f"{flag} {value} contradicts task {found.name!r}, which runs {key}={theirs!r}: drop "
                             f"{flag} or pick another task")
    return found.env_options(**given)


def run_all(policies: Sequence[str], scenarios: Sequence[str], seeds: Sequence[int], trace: bool = False,
            env_overrides: dict[str, Any] | None = None, task: str | None = None,
            progress: Callable[[int, int], None] | None = None) -> tuple[list[dict], dict[tuple[str, str], dict]]:
    """Every policy on every scenario (with ``env_overrides``), or on the suite ``task`` (its one
    scenario; the records carry its name), every name resolved before the first run; returns
    (records, traces keyed by (task or scenario, policy)). ``progress(done, total)``: after the
    names resolve and after each (scenario, policy) run."""
    jobs = [(s, p) for s in scenarios for p in policies]
    resolved = {(s, p): resolve_policy(p, s, task=task) for s, p in jobs}  # fail fast on bad names or paths
    records, traces = [], {}
    if progress:
        progress(0, len(jobs))
    for done, (scen, pol) in enumerate(jobs, 1):
        recs, tr = run_policy(resolved[(scen, pol)], scen, seeds, trace=trace, env_overrides=env_overrides, task=task)
        records += recs
        if tr is not None:
            traces[(task or scen, pol)] = tr
        if progress:
            progress(done, len(jobs))
    return records, traces


def without_untuned(policies: Sequence[str], runs: Sequence[dict[str, Any]]) -> tuple[list[str], list[str]]:
    """``policies`` less the tuned controllers whose parameters do not ship for every run's env
    options (``runs``: a list of them; a custom network or scenario file, a task not tuned), and a
    note on those left out (none: no note)."""
    contexts = [context_key(EnvConfig(**options)) for options in runs]
    missing = [p for p in policies
               if p in TUNED and not all(is_available(p.removesuffix("-tuned"), c) for c in contexts)]
    if not missing:
        return list(policies), []
    return [p for p in policies if p not in missing], [
        f"no tuned parameters ship for {missing} on these runs (`ramp-env tune` makes them for the suite's tasks and "
        "the built-in scenarios); comparing without them"]


def without_unavailable(policies: Sequence[str], runs: Sequence[tuple[str | None, dict[str, Any]]]
                        ) -> tuple[list[str], list[str]]:
    """``policies`` less the unavailable tuned ones (:func:`without_untuned`) and ``ppo`` unless a
    model ships for every run (``runs``: (task or None, env options with the scenario)), and the
    notes on those left out."""
    policies, notes = without_untuned(policies, [options for _, options in runs])
    if "ppo" not in policies:
        return policies, notes
    if any(options.get("network") for _, options in runs):
        why = "the shipped PPO models are for the paper's motorway"
    else:
        missing = []
        for task, options in runs:
            try:
                resolve_policy("ppo", options["scenario"], task=task)
            except ValueError:
                missing.append(task or options["scenario"])
        if not missing:
            return policies, notes
        why = f"no shipped PPO model for {missing}"
    return [p for p in policies if p != "ppo"], [*notes, f"{why}; comparing without 'ppo'"]


# ------------------------------------------------------------------ statistics
def t_quantile_975(df: int) -> float:
    """Two-sided 95 % Student t quantile (Cornish-Fisher expansion; exact table below df 3)."""
    if df < 1:
        return float("nan")
    if df <= 2:
        return (12.706, 4.303)[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2) + \
        (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3)


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (t distribution)."""
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return float(x.mean()) if x.size else float("nan"), float("nan")
    return float(x.mean()), float(t_quantile_975(x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))


def paired_difference(records: Sequence[dict], scenario: str, a: str, b: str, key: str = "tts",
                      task: str | None = None) -> tuple[float, float, float, float]:
    """Mean and 95 % CI of ``a - b`` over the seeds both ran on ``scenario`` (and ``task``: runs by
    task are apart from runs by scenario), and a's and b's means there."""
    ra = {r["seed"]: r[key] for r in records if _group(r) == (task, scenario) and r["policy"] == a}
    rb = {r["seed"]: r[key] for r in records if _group(r) == (task, scenario) and r["policy"] == b}
    common = sorted(set(ra) & set(rb))
    d, ci = mean_ci([ra[s] - rb[s] for s in common])
    return d, ci, float(np.mean([ra[s] for s in common])), float(np.mean([rb[s] for s in common]))


def _group(record: dict) -> tuple[str | None, str]:
    """(task or None, scenario): what a summary row is per, with the policy."""
    return record.get("task"), record["scenario"]


def summarize(records: Sequence[dict], baseline: str = BASELINE) -> list[dict]:
    """Per (task, scenario, policy): n, mean and 95 % CI of :data:`METRICS`; the paired TTS difference to
    ``baseline`` on the same seeds (absolute and % of the baseline's mean); and, where the
    ``oracle`` ran, the share of the oracle's gain, (TTS_base - TTS_policy) / (TTS_base - TTS_oracle)
    on the seeds all three ran."""
    rows = []
    tasks = list(TASKS)

    def group_order(g: tuple[str | None, str]) -> tuple:  # runs by scenario first, then by task in the suite's order
        return (g[0] is not None, tasks.index(g[0]) if g[0] in tasks else len(tasks), g[0] or "", g[1])

    keys = sorted({(_group(r), r["policy"]) for r in records}, key=lambda k: (group_order(k[0]), _order(k[1])))
    for (task, scenario), policy in keys:
        runs = sorted((r for r in records if _group(r) == (task, scenario) and r["policy"] == policy),
                      key=lambda r: r["seed"])
        row: dict[str, Any] = {"scenario": scenario, **({"task": task} if task is not None else {}), "policy": policy,
                               "n": len(runs), "causal": runs[0].get("causal", True)}
        for m in METRICS:
            row[m], row[f"{m}_ci95"] = mean_ci([r[m] for r in runs])
        has = {r["policy"] for r in records if _group(r) == (task, scenario)}
        if policy != baseline and baseline in has:
            d, ci, _, base_mean = paired_difference(records, scenario, policy, baseline, task=task)
            row.update({"tts_diff_vs_ref": d, "tts_diff_vs_ref_ci95": ci, "tts_diff_vs_ref_pct": 100.0 * d / base_mean})
            if "oracle" in has:
                row["share_of_oracle_gain"] = share_of_oracle_gain(records, scenario, policy, baseline, task=task)
        rows.append(row)
    return rows


def share_of_oracle_gain(records: Sequence[dict], scenario: str, policy: str, baseline: str,
                         task: str | None = None) -> float:
    by = {(r["policy"], r["seed"]): r["tts"] for r in records if _group(r) == (task, scenario)}
    seeds = sorted({s for (p, s) in by if p == policy} & {s for (p, s) in by if p == baseline}
                   & {s for (p, s) in by if p == "oracle"})
    base = np.mean([by[(baseline, s)] for s in seeds])
    gain_oracle = base - np.mean([by[("oracle", s)] for s in seeds])
    gain = base - np.mean([by[(policy, s)] for s in seeds])
    return float(gain / gain_oracle) if gain_oracle > 0 else float("nan")


def _order(policy: str) -> tuple[int, str]:
    names = list(policy_names())
    return (names.index(policy), "") if policy in names else (len(names), policy)


# ------------------------------------------------------------------ outputs
#: How the tables mark the model-based planners.
MARKS = {"mpc": "‡", "oracle": "†"}
FOOTNOTES = {"‡": ("‡ mpc: causal, privileged (reads the simulator state; forecasts demand from detector flows and ramp "
                   "arrivals; knows an incident only once it has started)."),
             "†": "† oracle: non-causal hindsight plan, the best found, not an optimum (knows the day's demand and breakdown flows in advance)."}


def _pm(mean: float, ci: float, fmt: str = ".0f") -> str:
    """``mean ± ci``, or the mean alone where the CI is undefined (a single day)."""
    return f"{mean:{fmt}} ± {ci:{fmt.lstrip('+')}}" if math.isfinite(ci) else f"{mean:{fmt}}"


def markdown_table(summary: Sequence[dict], baseline: str = BASELINE) -> str:
    """The summary as a Markdown table (mean +/- 95 % CI across days; the paired TTS *gain* over
    ``baseline``, baseline minus policy, positive = less time spent; the share of the oracle's
    gain where the oracle ran), with footnotes for the planners. The records keep the
    difference (``tts_diff_vs_ref``, policy minus baseline); only the table flips its sign."""
    share = any("share_of_oracle_gain" in r for r in summary)
    by_task = any("task" in r for r in summary)
    head = (("| task " if by_task else "") + "| scenario | policy | n | TTS (veh h) | TTD (veh km) | mean speed (km/h) | "
            f"max queue (veh) | time above storage (h) | TTS gain vs {baseline} (veh h) | TTS gain % |"
            + (" share of oracle's gain |" if share else ""))
    lines = [head, "|" + "---|" * (10 + share + by_task)]
    marks = set()
    for r in summary:
        diff = _pm(-r["tts_diff_vs_ref"], r["tts_diff_vs_ref_ci95"], "+.0f") if "tts_diff_vs_ref" in r else "—"
        pct = f"{-r['tts_diff_vs_ref_pct']:+.1f}" if "tts_diff_vs_ref" in r else "—"
        mark = MARKS.get(r["policy"], "")
        marks.add(mark)
        line = (f"| {r.get('task') or '—'} " if by_task else "") + (
            f"| {r['scenario']} | {r['policy']}{' ' + mark if mark else ''} | {r['n']} | {_pm(r['tts'], r['tts_ci95'])} | "
            f"{_pm(r['ttd'], r['ttd_ci95'])} | {_pm(r['mean_speed'], r['mean_speed_ci95'], '.1f')} | "
            f"{_pm(r['max_queue'], r['max_queue_ci95'])} | {r['time_above_storage']:.2f} | {diff} | {pct} |")
        if share:
            line += f" {r['share_of_oracle_gain']:.2f} |" if "share_of_oracle_gain" in r else " — |"
        lines.append(line)
    notes = [FOOTNOTES[m] for m in sorted(marks) if m]
    notes.append(f"TTS gain: paired over the same days, {baseline} minus policy, positive = less time spent; ± 95 % CI across days.")
    return "\n".join(lines) + "\n\n" + "\n".join(notes) + "\n"


def write_results(records: Sequence[dict], summary: Sequence[dict], out_dir: Path, markdown: str | None = None) -> dict[str, Path]:
    """Write ``runs.json`` (records and summary), ``runs.csv`` and ``summary.md`` (``markdown``, by
    default :func:`markdown_table` of the summary) into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "runs.json", "csv": out_dir / "runs.csv", "markdown": out_dir / "summary.md"}
    files.write_text(paths["json"], json.dumps({"records": list(records), "summary": list(summary)}, indent=1))
    table = io.StringIO(newline="")
    w = csv.DictWriter(table, fieldnames=list(dict.fromkeys(k for r in records for k in r)))
    w.writeheader()
    w.writerows(records)
    files.write_text(paths["csv"], table.getvalue())
    files.write_text(paths["markdown"], markdown_table(summary) if markdown is None else markdown)
    return paths


def save_traces(traces: dict[tuple[str, str], dict[str, np.ndarray]], path: Path) -> None:
    """Write the traces of :func:`run_all` (keyed by (run label, policy)) into one ``.npz`` file."""
    np.savez_compressed(path, **{f"{s}|{p}|{k}": v for (s, p), tr in traces.items() for k, v in tr.items()})


def load_traces(path: Path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """The traces :func:`save_traces` wrote into ``path``."""
    traces: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    with np.load(path) as npz:
        for key in npz.files:
            label, policy, series = key.split("|")
            traces.setdefault((label, policy), {})[series] = npz[key]
    return traces
