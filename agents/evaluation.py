"""The benchmark harness's runs by name: policies x scenarios (or suite tasks) x seeds -> run
records (:mod:`agents.rollout`), a policy found by its name in :mod:`agents.registry`. A suite task
(:data:`ramp_env.suite.TASKS`) runs with :func:`run_task`: its env options, and its name in the
records. The records' statistics are in :mod:`agents.statistics`, their tables and files in
:mod:`agents.results`.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from agents.registry import resolve_policy
from agents.rollout import Policy, run_policy
from baselines.tuned import TUNED, is_available
from ramp_env.dynamics import Simulator
from ramp_env.suite import Task, context_key, get_task
from ramp_env.task import EnvConfig


def run_task(policy: Policy | str, task: Task | str, seeds: Sequence[int], trace: bool = False,
             env_overrides: dict[str, Any] | None = None, draws: Sequence[int] | None = None,
             scenario_overrides: Mapping[str, Any] | None = None) -> tuple[list[dict], dict[str, np.ndarray] | None]:
    """:func:`~agents.rollout.run_policy` on a suite ``task`` (a :class:`~ramp_env.suite.Task` or its name): its env
    options, with ``env_overrides`` on top (agent-side ones; a traffic option that changes the task
    raises ValueError), the task's name in every record; ``policy``: a :class:`~agents.rollout.Policy` or a name
    (a registered agent's name finds its model for the task)."""
    task = get_task(task) if isinstance(task, str) else task
    options = task.env_options(**(env_overrides or {}))
    scenario = options.pop("scenario", "nominal")
    if isinstance(policy, str):
        policy = resolve_policy(policy, scenario, task=task.name)
    return run_policy(policy, scenario, seeds, trace=trace, env_overrides=options, task=task.name, draws=draws,
                      scenario_overrides=scenario_overrides)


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
