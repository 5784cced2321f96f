"""The policy registry: every name a run accepts, resolved to its :class:`~agents.rollout.Policy`
(:func:`resolve_policy`).

Policies are controller names (:data:`baselines.CONTROLLERS`), the model-based planners ``mpc``
(causal, privileged: it reads the simulator state) and ``oracle`` (the best plan found in hindsight,
not an optimum: it knows the day in advance, non-causal), the registered agents (:func:`register`,
:func:`agent_kinds`: this project's are in :mod:`agents.shipped_agents`), an outside method
(``PKG.MODULE:FACTORY``: :func:`callable_policy`), or a path to a saved model folder
(:func:`model_policy`).
"""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from agents.actors import MpcActor, OracleActor, PpoActor, controller_policy
from agents.model_folder import load_trained, read_meta
from agents.rollout import ActorBuild, Policy
from baselines import CONTROLLERS
from ramp_env.suite import ACTUATOR_OPTIONS, AGENT_OPTIONS
from ramp_env.task.config import EnvConfig
from ramp_env.envs.vector_env import RampMeteringVectorEnv

#: The model-based planners, names every policy list accepts.
PLANNERS = ("mpc", "oracle")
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

    ``policy(scenario, task)`` builds its :class:`~agents.rollout.Policy` for a run on ``scenario``, or on the suite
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
    static road (:class:`~ramp_env.road.network.Network`: segments, diagrams, ramps, storage), the signal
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
    else the model acting on the env's observation (:class:`~agents.actors.PpoActor`, its spaces checked against the env's)."""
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
