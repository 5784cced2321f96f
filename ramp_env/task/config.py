"""The env's keyword options, declared once (:mod:`ramp_env.options`): :class:`EnvConfig`, the
options every face takes (``gym.make(id, **options)``), and what they build (the network, the
scenario, the simulator).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from ramp_env.options import check_options, documented, forward, option, owned
from ramp_env.plants import CtmParams, MetanetParams, plant_class
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import Network, load_network, paper_network
from ramp_env.road.scenarios import BUILTIN_SCENARIOS, Scenario, load_scenario
from ramp_env.task.actions import parse_action
from ramp_env.task.observations import OBSERVATION_TYPES
from ramp_env.task.sensor_faults import SensorFaults

REWARD_BASELINES = (None, "no-metering")


class UnknownOptionError(TypeError, ValueError):
    """An unknown env option: a ``TypeError`` like Python's "unexpected keyword argument" (what
    clients such as torchrl probe for) and a ``ValueError`` (this project's bad-input error)."""


#: The reward weights' valid range (per veh h, per % point).
_WEIGHT = {"low": 0.0, "high": 1e6}


@documented
@dataclass(frozen=True)
class EnvConfig:
    """Keyword options of every env face (``gym.make(id, **options)``).

    Each option's default, unit, valid values and meaning are in its field's metadata
    (:class:`ramp_env.options.OptionSpec`): the one source of its generic checks, of the list below
    and of the docs' options table (docs/env_api.md). Options of the simulator, the plant, the
    scenario and the network are forwarded from the class that uses them
    (:func:`ramp_env.options.forward`).
    """

    scenario: str | Path | Scenario = option(
        "nominal", doc="the demand day (and incidents) the episode runs",
        allowed=", ".join(f"`{name}`" for name in BUILTIN_SCENARIOS) + ", a scenario TOML path or a `Scenario`")
    network: str | Path | Network | None = option(
        None, doc="the motorway (None: the scenario's own network if its file names one, else the paper's)",
        allowed="a network TOML path or a `Network`", optional=True)
    plant: str = forward(SimConfig, "plant", doc="the simulator: Godunov LWR with stochastic breakdown (`ramp_env.plants.ctm`), "
                         "or second-order METANET (`ramp_env.plants.metanet`; the breakdown options do not apply)")
    model: str | None = option(None, doc="deprecated name of `plant` (a DeprecationWarning; accepted for one more version)",
                               allowed="as `plant`", optional=True)
    metanet: Mapping[str, float] | None = option(None, doc="METANET's parameters (`plant=\"metanet\"` only)",
                                                 owner=MetanetParams, mapping=True, optional=True)
    demand_scale: float = forward(Scenario, "demand_scale", doc="every demand profile multiplied by this factor, on top of "
                                  "the scenario's own `demand_scale` (their product, too, in the range)")
    breakdown: str = forward(CtmParams, "breakdown")
    breakdown_shape: float = forward(CtmParams, "breakdown_shape")
    breakdown_scale: float = forward(CtmParams, "breakdown_scale")
    capacity_drop: float = forward(CtmParams, "capacity_drop")
    sensor_noise: float = option(0.0, doc="detector noise on occupancy, speed and flow (0: none)", unit="relative sd",
                                 low=0.0, high=1.0)
    sensor_faults: bool | Mapping[str, Any] | SensorFaults | None = option(
        None, doc="mainline detector stations that drop out (held, flagged) or stick (unflagged): `ramp_env.task.sensor_faults`, "
        "[the sensor-faults task](tasks_sensor_faults.md); on, the observation ends with a fault flag per segment "
        "and the info has `detector_fault`",
        allowed="None (off), True (the field-based defaults), a dict of `SensorFaults` fields, or a `SensorFaults`")
    observation: str = option("default", choices=OBSERVATION_TYPES,
                              doc="what the agent sees (`ramp_env.task.observations`; `rich` adds speeds, flows, ramp "
                              "demands and ramp flows)")
    history_cycles: int = option(1, doc="stack the observations of the last k cycles, oldest first", unit="cycles",
                                 low=1, high=64, integer=True)
    action: str | Mapping[str, Any] = option(
        "normalized", doc="what an action sets (`ramp_env.task.actions`)",
        allowed="a kind's name or `{\"type\": kind, **params}` (the action kinds' table)")
    metering: bool = forward(SimConfig, "metering",
                             doc="False: signals dark (the no-metering reference; actions validated, then ignored)")
    reward_scale: float = option(0.1, doc="reward = −reward_scale × TTS of the cycle (veh·h) − penalties",
                                 unit="per veh·h", **_WEIGHT)
    storage_penalty: float = option(0.0, doc="weight of the veh·h of queue above storage in the cycle",
                                    unit="per veh·h", **_WEIGHT)
    congestion_penalty: float = option(0.0, doc="weight of a shaping term: detector occupancy above critical, summed over "
                                       "segments (0: the reward is the TTS alone)", unit="per % point", **_WEIGHT)
    reward_baseline: str | None = option(
        None, choices=REWARD_BASELINES,
        doc="`no-metering` subtracts, each cycle, the TTS of the same day (same demand and breakdown draws) without "
        "metering, run in a shadow simulator: the reward becomes −reward_scale × (TTS − TTS without metering), an "
        "action-independent baseline, so the optimal policy is unchanged and most of the day-to-day variance goes "
        "(the KPIs in `info[\"kpis\"]` are unchanged)")
    demand_variation: bool = option(True, choices=(True, False), doc="False: the nominal demand day on every reset")
    cell_length_km: float | None = forward(Network, "cell_length_km", default=None, optional=True,
                                           doc="target cell length of the discretisation (0: one cell per segment; "
                                           "None: the network file's own, 0.5 km for the paper's motorway)")
    dt_s: float = forward(SimConfig, "dt_s")
    override_fraction: float | None = forward(SimConfig, "override_fraction")
    vsl: bool = option(False, choices=(True, False), allowed="True needs a network with a `[vsl]` table of gantries",
                       doc="variable speed limits on the network's gantries beside the ramp signals: one action entry per "
                       "gantry (its form follows `action`: `ramp_env.task.speed_limit_actions`), one observation entry "
                       "per gantry (its shown limit / the highest), `info[\"speed_limit_kmh\"]` "
                       "([variable speed limits](vsl.md))")

    @classmethod
    def from_kwargs(cls, config: Mapping[str, Any] | None = None, **kwargs: Any) -> "EnvConfig":
        """Merge an RLlib-style ``config`` dict with keywords; unknown names raise
        :class:`UnknownOptionError` (both TypeError and ValueError), listing the valid ones."""
        merged = {**dict(config or {}), **kwargs}
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(merged) - set(valid))
        if unknown:
            more = f" (unknown: {unknown})" if len(unknown) > 1 else ""
            raise UnknownOptionError(f"ramp_env got an unexpected keyword argument {unknown[0]!r}{more}; valid options: {valid}")
        return cls(**merged)

    def __post_init__(self) -> None:
        if self.model is not None:
            warnings.warn("the env option 'model' is deprecated: use 'plant' ('model' is accepted for one more version)",
                          DeprecationWarning, stacklevel=3)
            if self.plant not in (SimConfig.plant, self.model):  # the plant at its default, or the same
                raise ValueError(f"plant={self.plant!r} and its deprecated alias model={self.model!r} disagree")
            object.__setattr__(self, "plant", self.model)
            object.__setattr__(self, "model", None)
        check_options(self)
        object.__setattr__(self, "sensor_faults", SensorFaults.from_option(self.sensor_faults))
        parse_action(self.action)

    @property
    def action_kind(self) -> str:
        """The name of the action kind (the ``action`` option's name or its ``type``)."""
        return parse_action(self.action)[0].name

    def network_and_scenario(self) -> tuple[Network, Scenario]:
        """The network (with the cell length asked for) and the scenario (with ``demand_scale``)."""
        scen = self.scenario if isinstance(self.scenario, Scenario) else load_scenario(self.scenario)
        if isinstance(self.network, Network):
            net = self.network
        elif self.network is not None:
            net = load_network(self.network)
        elif scen.network is not None:  # the scenario names the network it runs on
            net = load_network(scen.network)
        else:
            net = paper_network()
        if self.cell_length_km is not None:
            net = net.with_cells(self.cell_length_km)
        if self.demand_scale != 1.0:
            scen = scen.with_overrides(demand_scale=scen.demand_scale * self.demand_scale)
        return net, scen

    def sim_config(self) -> SimConfig:
        """The simulator configuration these options describe: the options that go to
        :class:`SimConfig` and to the plant's ``Params`` (:func:`ramp_env.options.owned`)."""
        params = plant_class(self.plant).Params
        return SimConfig(params=params(**owned(self, params)), **owned(self, SimConfig))

    def build(self, n: int) -> Simulator:
        """The batched simulator these options describe, for ``n`` scenarios."""
        net, scen = self.network_and_scenario()
        return Simulator(net, scen, self.sim_config(), n=n)
