"""Grids of evaluations as Ray tasks: policies x scenarios x demand scales (x seeds), locally or on
a cluster, writing the same records as :func:`agents.evaluation.evaluate`.

Requires the ``ray`` extra (imported here only). One task is one (policy, scenario, demand scale)
over all the grid's seeds, the batch :func:`agents.rollout.run_policy` runs serially too, so
the records are identical to the serial harness's (the batched references, ``mpc`` and
``oracle``, plan all the batch's days together). ``ray.init(num_cpus=...)`` starts a local Ray;
``address`` joins a running cluster (``ray start --head`` on the head node, then
``ramp-env sweep ... --address auto``).

A grid TOML file::

    policies = ["no-metering", "alinea", "ip", "oracle"]
    scenarios = ["nominal", "lane-drop"]
    demand_scales = [0.9, 1.0, 1.1]     # optional, default [1.0]
    seeds = "0-19"
    network = "my_network.toml"         # optional
"""

from __future__ import annotations

import logging
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from agents.registry import resolve_policy
from agents.rollout import RunSpec, run_policy
from agents.seeds import parse_seeds


@dataclass(frozen=True)
class Grid:
    """What a sweep runs: every policy on every scenario and demand scale, over ``seeds``."""

    policies: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    demand_scales: tuple[float, ...] = (1.0,)
    env_overrides: dict[str, Any] = field(default_factory=dict)

    def jobs(self) -> list[tuple[str, str, float]]:
        return [(s, p, d) for s in self.scenarios for d in self.demand_scales for p in self.policies]


def grid_from_toml(path: str | Path) -> Grid:
    """A grid from a TOML file (see the module docstring); unknown keys raise, naming the valid ones."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"grid file not found: {path}")
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    valid = {"policies", "scenarios", "demand_scales", "seeds", "network"}
    unknown = sorted(set(data) - valid)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; valid: {sorted(valid)}")
    for key in ("policies", "scenarios", "seeds"):
        if key not in data:
            raise ValueError(f"{path}: {key} is required")
    seeds = parse_seeds(data["seeds"], option=f"{path}: seeds") if isinstance(data["seeds"], str) else list(data["seeds"])
    overrides = {"network": str(path.parent / data["network"])} if "network" in data else {}
    return Grid(tuple(data["policies"]), tuple(data["scenarios"]), tuple(int(s) for s in seeds),
                tuple(float(x) for x in data.get("demand_scales", [1.0])), overrides)


def _job(scenario: str, policy: str, scale: float, seeds: Sequence[int], overrides: dict[str, Any]) -> list[dict]:
    options = dict(overrides)
    if scale != 1.0:
        options["demand_scale"] = scale
    records, _ = run_policy(resolve_policy(policy, scenario), RunSpec.of_scenario(scenario, **options), list(seeds))
    if scale != 1.0:
        for r in records:
            r["demand_scale"] = scale
    return records


def run_serial(grid: Grid) -> list[dict]:
    """The grid's records, one job after the other (the reference for :func:`run_ray`)."""
    return [r for s, p, d in grid.jobs() for r in _job(s, p, d, grid.seeds, grid.env_overrides)]


def run_ray(grid: Grid, num_cpus: int | None = None, address: str | None = None,
            progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """The grid's records, each job a Ray task, in the order of :meth:`Grid.jobs`."""
    import ray

    for s, p, _ in grid.jobs():
        resolve_policy(p, s)  # fail fast, before starting Ray
    started = not ray.is_initialized()
    if started:
        quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
        if address:
            ray.init(address=address, **quiet)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, **quiet)
    try:
        remote = ray.remote(num_cpus=1)(_job)
        seeds = ray.put(list(grid.seeds))
        refs = [remote.remote(s, p, d, seeds, grid.env_overrides) for s, p, d in grid.jobs()]
        pending, done = list(refs), 0
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            done += len(ready)
            if progress:
                progress(done, len(refs))
        return [r for ref in refs for r in ray.get(ref)]
    finally:
        if started:
            ray.shutdown()
