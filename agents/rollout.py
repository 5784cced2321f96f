"""One policy on a batch of days: :func:`run_policy` runs a :class:`Policy` on the native vector
env, all seeds in one batch; seed s is the demand day ``env.reset(seed=s)`` gives. It returns one
record per run and, asked for, the per-cycle traces.

Record keys (one run): ``policy``, ``scenario``, ``task`` (the suite task's name; only in runs by
task), ``seed``, ``tts`` (veh h), ``ttd`` (veh km),
``mean_speed`` (km/h), ``tts_mainline``, ``tts_ramps``, ``tts_origin`` (veh h), ``max_queue``
(veh, largest over ramps), ``max_queue_<ramp>`` (veh), ``time_above_storage`` (h, summed over
ramps), ``excess`` (veh h of queue above storage), ``throughput`` (veh), ``breakdowns``,
``broken_h`` (bottleneck-hours broken), ``causal`` (False for the oracle). KPIs are those of
:mod:`ramp_env.plants.kpis`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ramp_env.plants.simulator import Simulator
from ramp_env.suite import ACTUATOR_OPTIONS, AGENT_OPTIONS, SuiteTask, get_task, task_of
from ramp_env.task.config import EnvConfig
from ramp_env.envs.vector_env import RampMeteringVectorEnv

#: What builds a policy's actor for a vector env whose episodes were just reset: ``build(venv, seeds)``.
ActorBuild = Callable[[RampMeteringVectorEnv, Sequence[int]], Any]


@dataclass
class Policy:
    """A named policy: the env options it needs, and how to build its actor for a vector env whose
    episodes were just reset with ``seeds``. ``privileged`` actors return greens (s) and step the
    env with :meth:`RampMeteringVectorEnv.step_greens`; ``causal`` is False for the oracle;
    ``check(venv)`` says why it cannot run on an env (None: it can)."""

    name: str
    env_options: dict[str, Any]
    build: ActorBuild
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


#: The info entries a trace keeps per cycle (:func:`run_policy`).
TRACE_KEYS = ("time_h", "occupancy_pct", "flow_vehph", "speed_kmh", "green_s", "queue_m", "queue_veh",
              "ramp_demand_vehph", "ramp_flow_vehph", "override", "tts")


@dataclass(frozen=True)
class RunSpec:
    """What a run drives, passed as one from the command line down to the env: the env ``options``
    (``scenario`` among them: a built-in scenario's name or a scenario file), the suite ``task`` they
    are (its name goes into the records, and the options are checked to be the task's; None: a run on
    a scenario), and ``scenario_overrides``, the reset option ``scenario`` (fields of the scenario
    replaced in every episode, e.g. ``{"variation": {"noise_source": "luck"}}``; None: as it is)."""

    options: Mapping[str, Any] = field(default_factory=lambda: {"scenario": "nominal"})
    task: str | None = None
    scenario_overrides: Mapping[str, Any] | None = None

    @classmethod
    def of_task(cls, task: SuiteTask | str, scenario_overrides: Mapping[str, Any] | None = None,
                **agent_options: Any) -> "RunSpec":
        """The suite ``task`` (a :class:`~ramp_env.suite.SuiteTask` or its name) with agent-side env
        options on top (a traffic option that changes the task raises ValueError)."""
        task = get_task(task) if isinstance(task, str) else task
        return cls(task.env_options(**agent_options), task.name, scenario_overrides)

    @classmethod
    def of_scenario(cls, scenario: str = "nominal", **options: Any) -> "RunSpec":
        """A run on ``scenario`` (a built-in name or a scenario file) with env ``options``."""
        return cls({**options, "scenario": scenario})

    @classmethod
    def given(cls, task: str | None, given: Mapping[str, Any]) -> "RunSpec":
        """The run a command asks for: the suite ``task``'s options with the ``given`` ones (None = not
        given) on top, ValueError where one contradicts the task's; without a task, the given options
        on the nominal scenario."""
        given = {k: v for k, v in given.items() if v is not None}
        if task is None:
            return cls.of_scenario(**given)
        found, default = get_task(task), EnvConfig()
        for key, value in given.items():
            theirs = found.options.get(key, getattr(default, key))
            if value != theirs:
                flag = "--" + key.replace("_", "-")
                raise ValueError(f"{flag} {value} contradicts task {found.name!r}, which runs {key}={theirs!r}: drop "
                                 f"{flag} or pick another task")
        return cls(found.env_options(**given), found.name)

    @property
    def scenario(self) -> Any:
        """The scenario the options run (a name or a file)."""
        return self.options.get("scenario", "nominal")

    @property
    def label(self) -> str:
        """The task's name, else the scenario's."""
        return self.task or str(self.scenario)

    def with_options(self, **options: Any) -> "RunSpec":
        """The same run with more env ``options`` (e.g. a demand scale of a sweep)."""
        return replace(self, options={**self.options, **options})

    def checked(self) -> "RunSpec":
        """Fail fast, with the loaders' messages, where the scenario or the network does not load or
        fit (ramps, lane changes, horizon, CFL); returns the spec."""
        cfg = EnvConfig(**self.options)
        net, scen = cfg.network_and_scenario()
        Simulator(net, scen, cfg.sim_config(), n=1)
        return self


def run_policy(policy: Policy, spec: RunSpec, seeds: Sequence[int], trace: bool = False,
               draws: Sequence[int] | None = None) -> tuple[list[dict], dict[str, np.ndarray] | None]:
    """Run ``policy`` on the run ``spec`` for every seed in one vector env; returns (records, traces).

    ``draws``: one luck draw per seed (the env's reset option ``draw``: the cases are (day, draw)
    pairs, and each record holds its ``draw``); None: every seed's own stream, records without a draw.

    ``trace``: also return per-cycle series, arrays (cycles, seeds, ...) of :data:`TRACE_KEYS`, the
    cell occupancies and, for controllers with one, the setpoints (for the paper's figures).
    The spec's task is recorded in each record (ValueError if the env options, the policy's
    included, run another traffic context).
    """
    task, scenario, scenario_overrides = spec.task, spec.scenario, spec.scenario_overrides
    options = {**spec.options, **policy.env_options}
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
