"""What every controller shares: the field measurements it may use, its static context, queue
management, and SB3's ``predict`` interface.

A controller sees what a field controller measures for each ramp: the occupancy and speed of its
measurement segment (the segment the ramp merges into: To_1, To_4, To_7 in the paper), its own
queue, arrival demand and flow into the motorway, and the green applied in the last cycle. The
integrating controllers feed back the *effective* green of the last cycle, measured ramp flow /
saturation flow x cycle, clipped to the green bounds (ALINEA's standard form r(k) = r(k-1) +
K_R (O* - O) with r(k-1) the measured ramp flow): the anti-windup. It reads them from the env's ``info`` (:meth:`Measurements.
from_info`) or from the ``rich`` observation (:meth:`Measurements.from_observation`); it never
touches the simulator.

With the env's ``sensor_faults`` on, a ramp whose measurement segment's detector is flagged (a
dropout: the reading is a held value) gets the controller's last green again, the field practice
of holding the last metering rate while the mainline detector is out (the controller's state moves
on with the held reading); a stuck detector is not flagged, so the controllers act on its constant
reading as a field controller would.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Mapping

import numpy as np

from ramp_env.task.actions import ACTION_TYPES
from ramp_env.task.local_control import effective_green_s
from ramp_env.road.network import SpeedLimits
from ramp_env.task.observations import (DEMAND, FAULT, GREEN, OCCUPANCY, QUEUE, RAMP_FLOW, SPEED, SPEED_SCALE_KMH,
                                   ObservationEntry)
from ramp_env.task.speed_limit_actions import FORM_OF_KIND
from ramp_env.suite import context_key
from ramp_env.task.metering import MeteringTask
from ramp_env.units import SECONDS_PER_HOUR


@dataclass(frozen=True)
class ControllerContext:
    """Static facts a traffic engineer configures a controller with (arrays over ramps).

    ``segment``: index of each ramp's measurement segment; ``critical_occupancy_pct`` and
    ``free_speed_kmh``: read off that segment's diagram; ``storage_veh``, ``saturation_vehph``: the
    ramp's; ``cycle_s``, ``green_min_s``, ``green_max_s``: the signal's; ``action``, ``n_segments``:
    the env's action kind and segment count; ``observation_records``: the env's observation entries
    (:class:`ramp_env.task.observations.ObservationEntry`, to decode observations); ``ramp_names``,
    ``segment_names``; with the env option ``vsl``: ``vsl`` (the network's
    :class:`~ramp_env.road.network.SpeedLimits`), per gantry the index of its bottleneck's segment (the
    one downstream of the gantry's segment, whose detector sits at its entry) and that segment's
    critical occupancy (%); ``plant`` (the env's ``plant``) and ``scenario`` (a built-in scenario's name on its own
    network, "" for a scenario file or another network): where tuned parameters are looked up.
    """

    segment: np.ndarray
    critical_occupancy_pct: np.ndarray
    free_speed_kmh: np.ndarray
    storage_veh: np.ndarray
    saturation_vehph: np.ndarray
    cycle_s: float
    green_min_s: float
    green_max_s: float
    action: str
    n_segments: int
    observation_records: tuple[ObservationEntry, ...] = ()
    ramp_names: tuple[str, ...] = ()
    segment_names: tuple[str, ...] = ()
    plant: str = "ctm"
    context: str = ""
    vsl: SpeedLimits | None = None
    gantry_bottleneck: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    gantry_critical_pct: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_ramps(self) -> int:
        return int(self.segment.size)

    @classmethod
    def from_task(cls, task: MeteringTask) -> "ControllerContext":
        net, cfg = task.network, task.config
        vsl, bottleneck = task.speed_limits, np.zeros(0, np.int64)
        if vsl is not None:
            last = len(net.segments) - 1
            bottleneck = np.array([min(net.segment_index(g.segment) + 1, last) for g in vsl.gantries], np.int64)
        return cls(
            segment=task.ramp_segment,
            critical_occupancy_pct=task.ramp_critical_pct,
            free_speed_kmh=task.ramp_free_speed_kmh,
            storage_veh=net.storage_veh,
            saturation_vehph=task.ramp_saturation_vehph,
            cycle_s=task.cycle_s,
            green_min_s=task.green_min,
            green_max_s=task.green_max,
            action=task.config.action_kind,
            n_segments=len(net.segments),
            observation_records=tuple(task.observation_records()),
            ramp_names=net.ramp_names,
            segment_names=net.segment_names,
            plant=str(cfg.plant),
            context=context_key(cfg),
            vsl=vsl,
            gantry_bottleneck=bottleneck,
            gantry_critical_pct=np.array([net.segments[g].diagram.critical_occupancy_pct for g in bottleneck]),
        )

    @classmethod
    def from_env(cls, env: Any) -> "ControllerContext":
        """From any env face (single, native vector, SB3 VecEnv, or a wrapper of one)."""
        base = getattr(env, "unwrapped", env)
        return cls.from_task(base.task)

    def action_from_green(self, green_s: np.ndarray) -> np.ndarray:
        """Env actions asking for ``green_s`` (s) (ValueError for kinds that do not set greens)."""
        return ACTION_TYPES[self.action].from_greens(green_s, self.green_min_s, self.green_max_s)


def _weather_keys(info: Mapping[str, Any]) -> dict[str, str]:
    """The info keys of the weather fields of :class:`Measurements`: the ``rain_*`` or ``snow_*`` ones,
    whichever the scenario has ({} without); renamed because one controller field reads either."""
    for p in ("rain", "snow"):
        if f"{p}_forecast" in info:
            return {"weather_capacity_loss": f"{p}_capacity_loss", "weather_forecast": f"{p}_forecast"}
    return {}


def _single(info: Mapping[str, Any]) -> bool:
    """Whether ``info`` is a single env's (its per-ramp entries 1-D), not a vector env's."""
    return np.ndim(info["queue_veh"]) == 1


#: Metadata of a :class:`Measurements` field whose info key is per segment: read at each ramp's measurement segment.
_AT_SEGMENT = {"at_segment": True}


@dataclass
class Measurements:
    """One cycle's field measurements per ramp, arrays (n, ramps).

    Each field is the env's info key of its name (:data:`ramp_env.task.info.ENTRIES` and the keys of the
    readings beyond the detectors), rows over sub-envs: occupancy_pct and speed_kmh of the measurement
    segment, queue_veh, ramp_demand_vehph (arrivals),
    ramp_flow_vehph (into the motorway), green_s (applied in the cycle just measured);
    detector_fault: the measurement segment's fault flag (bool), None without ``sensor_faults``;
    on a scenario with weather (:mod:`ramp_env.task.operator_info`): ``time_h`` (n,) the time of day
    (h), ``weather_capacity_loss`` (n,) the capacity share the rain or snow took in the last cycle
    and ``weather_forecast`` (n, 3) the day's forecast spell [start_h, end_h, capacity share] (the
    info's ``rain_*`` or ``snow_*`` keys); on a scenario
    with a calendar: ``time_h``, ``day_type`` (n, types) one-hot and ``event_start_h`` (n,); on a
    scenario with roadworks: ``time_h``, ``work_zone_plan`` (n, 3) the published lane closure
    [segment index, pick-up h, capacity share] and ``work_zone_loss`` (n,) the capacity share it
    took in the last cycle (0 once lifted); None otherwise.
    """

    occupancy_pct: np.ndarray = field(metadata=_AT_SEGMENT)
    speed_kmh: np.ndarray = field(metadata=_AT_SEGMENT)
    queue_veh: np.ndarray
    ramp_demand_vehph: np.ndarray
    ramp_flow_vehph: np.ndarray
    green_s: np.ndarray
    detector_fault: np.ndarray | None = field(default=None, metadata={**_AT_SEGMENT, "dtype": bool})
    time_h: np.ndarray | None = None
    weather_capacity_loss: np.ndarray | None = None
    weather_forecast: np.ndarray | None = None
    day_type: np.ndarray | None = None
    event_start_h: np.ndarray | None = None
    work_zone_plan: np.ndarray | None = None
    work_zone_loss: np.ndarray | None = None

    def effective_green_s(self, ctx: "ControllerContext") -> np.ndarray:
        """The green the ramp actually used in the last cycle (s): measured flow / saturation flow x
        cycle, clipped to the green bounds. Below the commanded green when demand ran out."""
        return effective_green_s(self.ramp_flow_vehph, ctx.saturation_vehph, ctx.cycle_s, ctx.green_min_s, ctx.green_max_s)

    @classmethod
    def from_info(cls, info: Mapping[str, Any], ctx: ControllerContext) -> "Measurements":
        """From an env info: a single env's dict, or a vector env's dict of arrays; a field whose key the
        info lacks stays None (KeyError for the detector and ramp readings)."""
        keys = _weather_keys(info)
        single = _single(info)
        values = {}
        for name, dtype, at_segment, required in _FIELDS:
            key = keys.get(name, name)
            if not required and key not in info:
                continue
            v = np.asarray(info[key], dtype=dtype)
            v = v[None] if single else v
            values[name] = v[:, ctx.segment] if at_segment else v
        return cls(**values)

    @classmethod
    def from_observation(cls, obs: np.ndarray, ctx: ControllerContext) -> "Measurements":
        """From the env's ``rich`` observation, its entries found by record in ``ctx.observation_records``
        (the newest row of a history stack). Values clipped to [0, 1] in the observation stay
        clipped (occupancy 100 %, queue at storage, demand at saturation flow)."""
        o = np.atleast_2d(np.asarray(obs, dtype=float))
        records = ctx.observation_records
        if o.shape[1] != len(records):
            raise ValueError(f"observation has {o.shape[1]} entries, the controller's env {len(records)}: pass that env's "
                             "observation (controllers read the 'rich' one)")
        index = {(e.feature, e.subject): i for i, e in enumerate(records) if not e.lag}  # this cycle's row

        def column(feature: str, subjects: list[str]) -> np.ndarray:
            try:
                return o[:, [index[(feature, s)] for s in subjects]]
            except KeyError:
                raise ValueError("controllers read the 'rich' observation: make the env with observation='rich', "
                                 "or use Measurements.from_info") from None

        seg = [ctx.segment_names[g] for g in ctx.segment]
        ramps = list(ctx.ramp_names)
        return cls(
            occupancy_pct=100.0 * column(OCCUPANCY, seg),
            speed_kmh=SPEED_SCALE_KMH * column(SPEED, seg),
            queue_veh=column(QUEUE, ramps) * ctx.storage_veh,
            ramp_demand_vehph=column(DEMAND, ramps) * ctx.saturation_vehph,
            ramp_flow_vehph=column(RAMP_FLOW, ramps) * ctx.saturation_vehph,
            green_s=column(GREEN, ramps) * ctx.cycle_s,
            detector_fault=column(FAULT, seg) > 0.5 if (FAULT, seg[0]) in index else None,
        )


#: Each field of :class:`Measurements` as :meth:`Measurements.from_info` reads it: name, dtype, whether at the
#: ramps' measurement segments, whether required.
_FIELDS = [(f.name, f.metadata.get("dtype", float), f.metadata.get("at_segment", False), f.default is MISSING)
           for f in fields(Measurements)]


@dataclass(frozen=True)
class QueueManagement:
    """Smaragdis & Papageorgiou (2003) queue control: r >= d - (w_max - w) / T, as a green time.

    ``max_queue_fraction``: w_max as a fraction of storage. The bound keeps the queue at or below
    w_max by the end of the next cycle; the env's own queue override stays in force beside it.
    """

    max_queue_fraction: float = 0.9

    def min_green_s(self, m: Measurements, ctx: ControllerContext) -> np.ndarray:
        w_max = self.max_queue_fraction * ctx.storage_veh
        r_min = m.ramp_demand_vehph - (w_max - m.queue_veh) * SECONDS_PER_HOUR / ctx.cycle_s
        return r_min / ctx.saturation_vehph * ctx.cycle_s


class Controller:
    """Base class: per-ramp, per-sub-env state; ``greens`` from measurements; SB3's ``predict``.

    Subclasses implement :meth:`_reset_rows` and :meth:`_greens`. ``env_options`` are the env
    options the controller needs (the ``rich`` observation; dark signals for no metering).
    """

    name = "controller"
    env_options: dict[str, Any] = {"observation": "rich"}

    def __init__(self, ctx: ControllerContext, queue_management: QueueManagement | None = None):
        self.ctx = ctx
        self.queue_management = queue_management
        self.n = 0

    def reset(self, n: int = 1, mask: np.ndarray | None = None) -> None:
        """Fresh controller state for ``n`` sub-envs, or only where ``mask`` is True."""
        if mask is None or self.n != n:
            self.n = n
            self._allocate(n)
            self.last_green_s = np.zeros((n, self.ctx.n_ramps))
            mask = np.ones(n, dtype=bool)
        if np.any(mask):
            mask = np.asarray(mask, dtype=bool)
            self.last_green_s[mask] = self.ctx.green_max_s  # the signals' green at reset
            self._reset_rows(mask)

    def greens(self, m: Measurements) -> np.ndarray:
        """Green times (s) per sub-env and ramp for the next cycle, in [green_min_s, green_max_s]."""
        if self.n != m.occupancy_pct.shape[0]:
            self.reset(m.occupancy_pct.shape[0])
        g = self._greens(m)
        if m.detector_fault is not None:  # hold the last green while the mainline detector is out
            g = np.where(m.detector_fault, self.last_green_s, g)
        if self.queue_management is not None:
            g = np.maximum(g, self.queue_management.min_green_s(m, self.ctx))
        g = np.clip(g, self.ctx.green_min_s, self.ctx.green_max_s)
        self.last_green_s = g.copy()
        return g

    def act(self, info: Mapping[str, Any]) -> np.ndarray:
        """Env actions from an env info (field measurements)."""
        return self._as_action(self.greens(Measurements.from_info(info, self.ctx)), info)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's signature: env actions for a (batch of) rich observation(s)."""
        obs = np.asarray(observation)
        batch = obs.ndim == 2
        n = obs.shape[0] if batch else 1
        if episode_start is not None:
            self.reset(n, np.atleast_1d(np.asarray(episode_start, dtype=bool)))
        elif self.n != n:
            self.reset(n)
        actions = self._entries(self.greens(Measurements.from_observation(obs, self.ctx)))
        return (actions if batch else actions[0]), None

    def _as_action(self, greens: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        actions = self._entries(greens)
        return actions[0] if _single(info) else actions

    def _entries(self, greens: np.ndarray) -> np.ndarray:
        """Env action entries (n, ...) for greens (n, ramps) in s; with the env option ``vsl``, a ramp
        controller shows no limit (the highest, which is the run without vsl)."""
        actions = self.ctx.action_from_green(greens)
        if self.ctx.vsl is None:
            return actions
        form = FORM_OF_KIND[self.ctx.action](self.ctx.vsl)
        no_limit = form.from_limits(np.full((actions.shape[0], len(self.ctx.vsl.gantries)), self.ctx.vsl.high_kmh))
        return np.concatenate([actions, no_limit.astype(actions.dtype)], axis=1)

    # subclass hooks ---------------------------------------------------------
    def _allocate(self, n: int) -> None:
        """Allocate state arrays for ``n`` sub-envs."""

    def _reset_rows(self, rows: np.ndarray) -> None:
        """Reset the state of the sub-envs where ``rows`` is True."""

    def _greens(self, m: Measurements) -> np.ndarray:
        raise NotImplementedError
