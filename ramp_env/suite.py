"""The benchmark suite: named tasks, each a registered Gymnasium id and a bundle of env options.

A :class:`SuiteTask` is what every command and face runs by name (``gym.make(task.env_id)``, the CLI's
``--task``): its env options (scenario, plant, network, demand scale, sensors, ...), what it tests,
the rule it was sized by (demand/capacity arithmetic, never a controller's result; designed on
validation days 100-149 only) and how it is scored. A task with room is scored as a share of its
reference (the best known plan's gain over dark signals); a *do-no-harm* task (its reference gain
not reliably above :data:`DO_NO_HARM_ROOM_PCT` of dark-signal TTS: the lower end of its 95 % CI
below it) by its TTS change against dark signals, which must not be worse than
:data:`DO_NO_HARM_LIMIT_PCT`.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

#: A task whose reference gain is not reliably above this share of dark-signal TTS (%), the lower
#: end of its 95 % CI below it, is a do-no-harm task.
DO_NO_HARM_ROOM_PCT = 2.0
#: The worst TTS change against dark signals (%, negative = more time spent) a do-no-harm task allows.
DO_NO_HARM_LIMIT_PCT = -0.5
#: Env options that change what the agent sees, does or is paid, not the traffic it faces: two
#: configs differing only in these run the same task (and a controller's tuned parameters carry
#: over), and the only ones a policy, a model folder or a submission may set when it is scored.
#: Every other option (scenario, plant, network, demand scale and its day-to-day variation,
#: breakdown, sensors, ...) is traffic context, which the task fixes.
AGENT_OPTIONS = frozenset({"observation", "history_cycles", "action", "metering", "reward_scale", "storage_penalty",
                           "congestion_penalty", "reward_baseline"})


@dataclass(frozen=True)
class SuiteTask:
    """One suite task: ``name`` (the CLI's ``--task``), its Gymnasium ``env_id``, its env ``options``
    (:class:`ramp_env.task.config.EnvConfig` fields), what it ``tests`` and its ``sizing`` rule (one line
    each), and whether it is a ``do_no_harm`` task (scored by TTS change vs dark signals, %). Not
    :class:`ramp_env.task.metering.MeteringTask`, the env's core (spaces, actions, reward) every face shares."""

    name: str
    env_id: str
    options: Mapping[str, Any]
    tests: str
    sizing: str
    do_no_harm: bool = False
    extra: Mapping[str, Any] = field(default_factory=dict)
    #: The task file it was read from (:func:`load_task_file`); None for a suite task.
    source: Path | None = None
    #: Where the tuned controllers' parameters of a task file lie (``<context>-<policy>.json``;
    #: None: the shipped ``baselines/params/``).
    params_dir: Path | None = None

    def env_options(self, **overrides: Any) -> dict[str, Any]:
        """The task's env options with ``overrides`` on top (a new dict)."""
        return {**self.options, **overrides}

    @property
    def scenario(self) -> str:
        """The scenario name or file the task runs."""
        return str(self.options.get("scenario", "nominal"))

    @property
    def plant(self) -> str:
        """The plant the task runs on."""
        return str(self.options.get("plant", "ctm"))


#: The tasks by name, in the order tables list them.
TASKS: dict[str, SuiteTask] = {t.name: t for t in (
    SuiteTask("nominal", "ramp_env/RampMetering-v2", {"scenario": "nominal"},
         "coordinated metering of a recurrent morning peak (the paper's motorway, Godunov plant)",
         "critical merge S4 at a 15-min peak of 1.05-1.10 x capacity, its excess fitting upstream storage "
         "(data/scenario_nominal.toml)"),
    SuiteTask("nominal-metanet", "ramp_env/RampMeteringMetanet-v2", {"scenario": "nominal", "plant": "metanet"},
         "the same day on the second-order METANET plant (transfer across plants)",
         "as nominal (the same demand; METANET fitted to the same field targets)"),
    SuiteTask("lane-drop", "ramp_env/RampMeteringLaneDrop-v2", {"scenario": "lane-drop"},
         "the paper's sudden change, S2 at 2 lanes 07:30-08:30, a bottleneck upstream of every metered merge",
         "nominal demand; the lane drop's arrivals exceed its 2-lane capacity with no ramp upstream but R1",
         do_no_harm=True),
    SuiteTask("heavy", "ramp_env/RampMeteringHeavy-v2", {"scenario": "nominal", "demand_scale": 1.1},
         "a heavier peak than storage can absorb (queue management against mainline gains)",
         "nominal x 1.1: S4's 15-min peak at 1.16 x capacity, 1159 veh above 0.95 x capacity against 400 veh of "
         "usable storage upstream (scripts/size_scenarios.py --demand-scale 1.1)"),
    SuiteTask("light", "ramp_env/RampMeteringLight-v2", {"scenario": "nominal", "demand_scale": 0.9},
         "a day light enough that metering should stay out of the way",
         "nominal x 0.9: S4's 15-min peak at 0.95 x capacity, 7 min above 0.95 x capacity "
         "(scripts/size_scenarios.py --demand-scale 0.9)", do_no_harm=True),
    SuiteTask("incident", "ramp_env/RampMeteringIncident-v2", {"scenario": "incident"},
         "one random incident a day (segment, start, lognormal duration, HCM 2010 Exh. 10-17 capacity left), "
         "seen only through the detectors",
         "nominal demand; any segment S1-S7; starts 06:30-09:00: from 06:30 the arrivals everywhere exceed what one "
         "blocked lane leaves (0.49 C), and a median incident starting at 09:00 clears by 10:00 "
         "(data/scenario_incident.toml)"),
    SuiteTask("rain", "ramp_env/RampMeteringRain-v2", {"scenario": "rain"},
         "the nominal day with a morning rain spell (HCM 2010 Exh. 10-15 capacity loss by intensity, 5 % free-flow "
         "speed), forecast in the morning and shown to the controller, its start and length off the forecast",
         "nominal demand; forecast starts 06:30-08:30 so that a median 60-min spell overlaps S4's peak; a median heavy "
         "spell at 07:30 queues 838 veh at S4 (D/D/1, no metering) against 400 veh of usable storage "
         "(data/scenario_rain.toml)"),
    SuiteTask("snow", "ramp_env/RampMeteringSnow-v2", {"scenario": "snow"},
         "the nominal day with a morning snowfall (HCM 2010 Exh. 10-15 snow rows: 4-22 % of capacity; free-flow speed "
         "up to 13 %, Agarwal et al. 2005), forecast in the morning and shown to the controller, its start and length off "
         "the forecast",
         "nominal demand; forecast starts 06:30-08:30 so that a median 60-min spell overlaps S4's peak; a median spell at "
         "07:30 queues 310-1322 veh at S4 by class (D/D/1, no metering) against 400 veh of usable storage "
         "(data/scenario_snow.toml)"),
    SuiteTask("calendar", "ramp_env/RampMeteringCalendar-v2", {"scenario": "calendar"},
         "the nominal day as a workday, a holiday (demand x 0.85) or a day with a planned event (1400 veh in the hour "
         "before its published start), the day's type and the event's start shown to the controller from 06:00",
         "nominal demand; the event's 1400 veh bring S4's mean demand over the hour before the latest start (08:30-09:30) "
         "from 0.81 to 1.05 x capacity, the nominal peak's level; holidays at 0.90 x capacity (data/scenario_calendar.toml)"),
    SuiteTask("roadworks", "ramp_env/RampMeteringRoadworks-v2", {"scenario": "roadworks"},
         "the nominal day with an overnight one-lane closure (HCM 2010 short-term work zone, 1600 pc/h per open lane) "
         "on a segment S1-S7, its published pick-up (06:15-07:00) shown to the controller, lifted late by a random overrun",
         "nominal demand; a closure lifted at 06:37 queues 470-520 veh on S4-S6, one lifted at 07:00 up to 1120 veh "
         "that meets the peak (D/D/1, no metering) against 400 veh of usable storage (data/scenario_roadworks.toml)",
         do_no_harm=True),
    SuiteTask("sensor-faults", "ramp_env/RampMeteringSensorFaults-v2",
         {"scenario": "nominal", "sensor_faults": True, "sensor_noise": 0.05},
         "the nominal day seen through faulty detectors: mainline stations drop out (held, flagged) or stick "
         "(unflagged), plus 5 % relative noise (ramp_env.task.sensor_faults, docs/tasks_sensor_faults.md)",
         "nominal demand; 22 % of station-cycles faulty, PeMS District 11's share of samples not good "
         "(Chen, Kwon & Varaiya, PeMS report, 2001-02 data), 19 % dropout / 3 % stuck"),
    SuiteTask("corridor", "ramp_env/RampMeteringCorridor-v2", {"scenario": "corridor"},
         "coordination at scale: a generated 32 km motorway, 10 metered on-ramps, 9 off-ramps, three bottlenecks "
         "(one agent per ramp in the PettingZoo face)",
         "nominal's rule merge by merge (scripts/make_corridor.py): M3, M6, M9 at a 15-min peak of 1.06 x capacity, "
         "each one's excess above 0.95 x capacity (437, 389, 370 veh) within its 3-ramp cluster's 480 veh of usable "
         "storage; the other merges at 0.85-0.93"),
    SuiteTask("nominal-vsl", "ramp_env/RampMeteringVsl-v2", {"scenario": "nominal", "vsl": True},
         "the nominal day with variable speed limits beside the ramp signals (gantries over S1's last 1.5 km and S3)",
         "as nominal; the gantries are the application areas upstream of the S2 lane drop and the S4 merge "
         "(data/paper_network.toml)"),
    SuiteTask("lane-drop-vsl", "ramp_env/RampMeteringLaneDropVsl-v2", {"scenario": "lane-drop", "vsl": True},
         "the S2 incident with speed limits upstream of it: a lever where the ramps alone have no authority",
         "as lane-drop; gantry G1 over S1's last 1.5 km, upstream of the lane drop (mainstream flow control, "
         "Carlson et al. 2011)"),
)}


#: The tasks read from task files in this process (:func:`load_task_file`), by name: found by
#: name like the suite's, never among :data:`TASKS` (``all`` is the suite).
FILE_TASKS: dict[str, SuiteTask] = {}
#: A task file's keys (TOML), with what each holds; ``[options]`` holds env options
#: (:class:`ramp_env.task.config.EnvConfig` fields), paths relative to the task file.
TASK_FILE_KEYS = {
    "name": "required: the task's name (letters, digits, '-', '_'; not a suite task's): in records, file names, --task",
    "tests": "what the task tests (one line)",
    "sizing": "the physical rule it was sized by (one line; scripts/size_scenarios.py prints the arithmetic)",
    "do_no_harm": "true for a day light enough that metering should stay out of the way (informative: the score "
                  "decides from its references' room, as for the suite)",
    "params": "folder of its tuned controllers' parameters, relative to the file (ramp-env tune --task FILE --out it)",
    "options": "required table: the env options, e.g. scenario = \"scenario.toml\", network = \"network.toml\", "
               "demand_scale, plant, sensor_noise (paths relative to the file)",
}


def get_task(name: str) -> SuiteTask:
    """The task called ``name`` (a suite task, or one read from a task file), or read from the task
    file ``name`` (a path ending in ``.toml``: :func:`load_task_file`); ValueError listing the valid names."""
    if name in TASKS:
        return TASKS[name]
    if name in FILE_TASKS:
        return FILE_TASKS[name]
    if str(name).endswith(".toml"):
        return load_task_file(name)
    raise ValueError(f"task: unknown task {name!r}; valid: {list(TASKS)}, or a task file (.toml)")


def load_task_file(path: str | Path) -> SuiteTask:
    """Read, check and register (:data:`FILE_TASKS`) the task file ``path`` (TOML,
    :data:`TASK_FILE_KEYS`); its scenario and network paths are taken from the file's folder.
    ValueError naming the file and the key at fault."""
    import re
    import tomllib

    from ramp_env.road.network import no_unknown_keys
    from ramp_env.task.config import EnvConfig

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"task file not found: {path}")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: not TOML ({err})") from None
    no_unknown_keys(str(path), data, set(TASK_FILE_KEYS))
    name, options = data.get("name"), data.get("options")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}", name):
        raise ValueError(f"{path}: name: {TASK_FILE_KEYS['name']}; got {name!r}")
    if name in TASKS:
        raise ValueError(f"{path}: name {name!r} is a suite task's; valid names are any other")
    if not isinstance(options, dict):
        raise ValueError(f"{path}: [options] is required: {TASK_FILE_KEYS['options']}")
    for key in ("tests", "sizing", "params"):
        if not isinstance(data.get(key, ""), str):
            raise ValueError(f"{path}: {key} must be a string, got {data[key]!r}")
    if not isinstance(data.get("do_no_harm", False), bool):
        raise ValueError(f"{path}: do_no_harm must be true or false, got {data['do_no_harm']!r}")
    options = {k: str(path.parent / v) if k in ("scenario", "network") and isinstance(v, str) and v.endswith(".toml")
               else v for k, v in options.items()}
    try:
        config = EnvConfig.from_kwargs(options)
        config.network_and_scenario()
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: [options]: {err}") from None
    bad = sorted(set(options) & AGENT_OPTIONS)
    if bad:
        raise ValueError(f"{path}: [options] {bad}: what the agent sees, does or is paid is the agent's choice, not the task's")
    task = SuiteTask(name, "ramp_env/RampMetering-v2", options, data.get("tests", ""), data.get("sizing", ""),
                data.get("do_no_harm", False), source=path.resolve(),
                params_dir=(path.parent / data["params"]).resolve() if "params" in data else None)
    FILE_TASKS[name] = task
    return task


def _plain(value: Any) -> Any:
    return str(value) if isinstance(value, Path) else value


def _traffic(options: Mapping[str, Any], config: Any) -> dict[str, Any]:
    """``options`` less the agent-side ones and those at ``config``'s class defaults."""
    defaults = {f.name: f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]
                for f in fields(config)}
    return {k: _plain(v) for k, v in options.items() if k not in AGENT_OPTIONS and _plain(v) != _plain(defaults[k])}


def traffic_options(config: Any) -> dict[str, Any]:
    """The traffic-context options (all but :data:`AGENT_OPTIONS`) of ``config`` (an
    :class:`ramp_env.task.config.EnvConfig`) that differ from their defaults."""
    return _traffic({f.name: getattr(config, f.name) for f in fields(config)}, config)


def task_of(config: Any) -> SuiteTask | None:
    """The suite task ``config`` (an :class:`ramp_env.task.config.EnvConfig`) runs: the one whose options
    equal its traffic options (:func:`traffic_options`; agent-side options may differ), or None."""
    mine = traffic_options(config)
    # the task's options through the config class, so that normalised values (sensor_faults=True) compare equal
    return next((t for t in (*TASKS.values(), *FILE_TASKS.values()) if traffic_options(type(config)(**t.options)) == mine),
                None)


#: Options that add an actuator without changing the traffic: part of a task, not of the context
#: its ramp controllers are tuned in (on ``nominal-vsl`` they run as on ``nominal``, showing no limit).
ACTUATOR_OPTIONS = frozenset({"vsl"})


def context_key(config: Any) -> str:
    """The name of the traffic context ``config`` describes, the key of shipped tuned parameters:
    the suite task it runs without its extra actuators (:func:`task_of`, :data:`ACTUATOR_OPTIONS`
    off), else ``<scenario>`` or ``<scenario>-<plant>`` for a built-in scenario with every other
    traffic option at its default (``lane-drop-metanet``), else "" (a scenario file, another
    network, a demand scale no task has: nothing ships for it)."""
    config = replace(config, **{k: False for k in ACTUATOR_OPTIONS if getattr(config, k)})
    task = task_of(config)
    if task is not None:
        return task.name
    from ramp_env.road.scenarios import BUILTIN_SCENARIOS

    rest = traffic_options(config)
    scenario, plant = rest.pop("scenario", "nominal"), rest.pop("plant", "ctm")
    if rest or not (isinstance(scenario, str) and scenario in BUILTIN_SCENARIOS):
        return ""
    return scenario if plant == "ctm" else f"{scenario}-{plant}"


def tasks_markdown() -> str:
    """The suite as a Markdown table: name, Gymnasium id, env options, what it tests, its sizing
    rule and how it is scored."""
    share = "share of the reference's gain over dark signals"
    harm = f"do-no-harm: TTS change vs dark signals >= {DO_NO_HARM_LIMIT_PCT:g} %"
    lines = ["| task | Gymnasium id | env options | what it tests | sizing rule | scored as |",
             "|---|---|---|---|---|---|"]
    for t in TASKS.values():
        options = ", ".join(f"`{k}={v!r}`" for k, v in t.options.items())
        lines.append(f"| `{t.name}` | `{t.env_id}` | {options} | {t.tests} | {t.sizing} | {harm if t.do_no_harm else share} |")
    return "\n".join(lines) + "\n"


def task_names(text: str) -> list[str]:
    """Task names from a comma-separated list of names and task files, ``all`` for every suite
    task; ValueError on an unknown one. A task file's entry becomes its task's name."""
    names = list(TASKS) if text.strip() == "all" else [t.strip() for t in text.split(",") if t.strip()]
    return [get_task(name).name for name in names]
