"""The benchmark harness's runs by name: policies x runs (:class:`agents.rollout.RunSpec`: a
scenario or a suite task with env options) x seeds -> run records (:mod:`agents.rollout`), a policy
found by its name in :mod:`agents.registry`. A suite task (:data:`ramp_env.suite.TASKS`) runs with
:func:`run_task`: its env options, and its name in the records. The records' statistics are in :mod:`agents.statistics`, their tables and files in
:mod:`agents.results`.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from agents.registry import resolve_policy
from agents.rollout import Policy, RunSpec, run_policy
from baselines.tuned import TUNED, is_available
from ramp_env.suite import SuiteTask, context_key
from ramp_env.task.config import EnvConfig


def run_task(policy: Policy | str, task: SuiteTask | str, seeds: Sequence[int], trace: bool = False,
             env_overrides: dict[str, Any] | None = None, draws: Sequence[int] | None = None,
             scenario_overrides: Mapping[str, Any] | None = None) -> tuple[list[dict], dict[str, np.ndarray] | None]:
    """:func:`~agents.rollout.run_policy` on a suite ``task`` (a :class:`~ramp_env.suite.SuiteTask` or its
    name; :meth:`RunSpec.of_task <agents.rollout.RunSpec.of_task>` with ``env_overrides`` and
    ``scenario_overrides``); ``policy``: a :class:`~agents.rollout.Policy` or a name (a registered
    agent's name finds its model for the task)."""
    spec = RunSpec.of_task(task, scenario_overrides, **(env_overrides or {}))
    return run_policy(resolved(policy, spec), spec, seeds, trace=trace, draws=draws)


def resolved(policy: Policy | str, spec: RunSpec) -> Policy:
    """``policy``, or the policy of that name for the run ``spec`` (:func:`~agents.registry.resolve_policy`)."""
    return resolve_policy(policy, spec.scenario, task=spec.task) if isinstance(policy, str) else policy


def evaluate(policies: Iterable[str], specs: Iterable[RunSpec], seeds: Sequence[int],
             progress: Callable[[str], None] | None = None) -> list[dict]:
    """Every policy on every run in ``specs``, on every seed; one record per run."""
    records: list[dict] = []
    for spec in specs:
        for name in policies:
            if progress:
                progress(f"{name} on {'task ' if spec.task else ''}{spec.label}")
            records += run_policy(resolved(name, spec), spec, seeds)[0]
    return records


def run_all(policies: Sequence[str], specs: Sequence[RunSpec], seeds: Sequence[int], trace: bool = False,
            progress: Callable[[int, int], None] | None = None) -> tuple[list[dict], dict[tuple[str, str], dict]]:
    """Every policy on every run in ``specs``, every name resolved before the first run; returns
    (records, traces keyed by (task or scenario, policy)). ``progress(done, total)``: after the
    names resolve and after each (run, policy)."""
    jobs = [(i, p) for i in range(len(specs)) for p in policies]
    found = {(i, p): resolved(p, specs[i]) for i, p in jobs}  # fail fast on bad names or paths
    records, traces = [], {}
    if progress:
        progress(0, len(jobs))
    for done, (i, pol) in enumerate(jobs, 1):
        recs, tr = run_policy(found[(i, pol)], specs[i], seeds, trace=trace)
        records += recs
        if tr is not None:
            traces[(specs[i].label, pol)] = tr
        if progress:
            progress(done, len(jobs))
    return records, traces


def without_untuned(policies: Sequence[str], runs: Sequence[RunSpec]) -> tuple[list[str], list[str]]:
    """``policies`` less the tuned controllers whose parameters do not ship for every run in
    ``runs`` (a custom network or scenario file, a task not tuned), and a note on those left out
    (none: no note)."""
    contexts = [context_key(EnvConfig(**spec.options)) for spec in runs]
    missing = [p for p in policies
               if p in TUNED and not all(is_available(p.removesuffix("-tuned"), c) for c in contexts)]
    if not missing:
        return list(policies), []
    return [p for p in policies if p not in missing], [
        f"no tuned parameters ship for {missing} on these runs (`ramp-env tune` makes them for the suite's tasks and "
        "the built-in scenarios); comparing without them"]
