"""The :class:`Plant` interface: what a plant adds to the :class:`~ramp_env.plants.simulator.Simulator`.

The simulator owns what every plant shares: the state arrays (:data:`STATE`, one declared list, the
kernel's state tuple and the rows of :meth:`~ramp_env.plants.simulator.Simulator.snapshot`), the demand
days, lane schedules and breakdown flows, the ramp queues and the origin queue, the queue override,
storage, the cycle outputs (:class:`CycleOutput`) and the KPI sums. A plant supplies its physics:

* ``Params``: its own parameters dataclass (``SimConfig.params``), built from keywords of its fields
  (the env forwards some as options, :func:`ramp_env.options.forward`; the plant knows none of them);
* ``kernels``: its compiled cycle kernels ``(block, parallel)``: ``block(args, lo, hi)`` advances
  scenarios ``lo`` .. ``hi - 1`` one signal cycle (the shared per-cycle code of
  :mod:`ramp_env.plants.cycle` around its physics), ``parallel(args, n_chunks)`` runs blocks on
  numba's threads; both return False (and change nothing) if a scenario is past its horizon;
* :meth:`Plant.static` and :meth:`Plant.constants`: its static arrays (a named tuple ``Static``
  with the :data:`SHARED_STATIC` fields among its own) and numbers (``Consts``, the signal's
  :data:`SIGNAL_CONSTS` first) in the kernel's argument (:data:`KernelArgs`);
* hooks for the start of a day (its own equilibrium), a scenario's initial state and its
  equilibrium curves (the plant card).

Adding a plant: one module with a ``Plant`` subclass, and its line in :data:`ramp_env.plants.PLANTS`.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Protocol

import numpy as np

from ramp_env.road.network import Network
from ramp_env.road.signals import SignalConfig
from ramp_env.units import VEHICLE_LENGTH_KM


class SimConfigView(Protocol):
    """What a plant reads of the simulator's configuration (:class:`ramp_env.plants.simulator.SimConfig`):
    its parameters, the signals, the queue override's share of storage (None: none)."""

    params: Any
    signal: SignalConfig
    override_fraction: float | None


class SimulatorView(Protocol):
    """What a plant reads and writes of the simulator (:class:`ramp_env.plants.simulator.Simulator`, which
    drives the plants; they only touch its arrays): the lanes in use per slot, cycle and cell, and
    METANET's speeds (n, cells) km/h."""

    lanes_schedules: np.ndarray
    speed: np.ndarray

#: The state arrays (over scenarios) of every simulator, in the kernel's order: densities ``rho``
#: (n, cells) veh/km, ramp ``queue`` (n, ramps) veh, ``origin_queue`` (n,) veh, ``counters`` (n, 2)
#: cumulative [entered, exited] veh, cycle index ``k`` (n,), CTM's ``broken`` (n, cells) and
#: ``inflow_hist`` (n, cells, window) veh/h, METANET's ``speed`` (n, cells) km/h.
STATE = ("rho", "queue", "origin_queue", "counters", "k", "broken", "inflow_hist", "speed")

#: The kernel's argument, every part a named tuple read by field name: ``state`` (:data:`State`),
#: ``inputs`` (:data:`Inputs`), the plant's ``static`` arrays and ``consts`` (its ``Static`` and
#: ``Consts``), ``outs`` (:data:`CycleArrays`), ``kpi`` (:data:`ramp_env.plants.kpis.KpiArrays`) and the
#: ``active`` mask (n,).
KernelArgs = namedtuple("KernelArgs", ("state", "inputs", "static", "consts", "outs", "kpi", "active"))
State = namedtuple("State", STATE)
#: Per scenario: demand (n, cycles, [origin, ramps...]) veh/h, the greens of the cycle (n, ramps) s,
#: lanes in use (n, cycles, cells), breakdown flows (n, cells) as fractions of capacity, and the speed
#: limit of the cycle per cell (n, cells) km/h, as drivers take it: (1 + alpha) x the gantry's shown
#: limit (:class:`ramp_env.road.network.SpeedLimits`), +inf where no limit holds.
Inputs = namedtuple("Inputs", ("demand_days", "green", "lanes_schedules", "breakdown_fraction", "speed_limit"))
#: The first fields of every plant's ``Consts``: dark signals or not, cycle (s), internal steps, green bounds (s).
SIGNAL_CONSTS = ("metering", "cycle_s", "n_sub", "green_min_s", "green_max_s")
#: The static fields every plant's ``Static`` has (read by :mod:`ramp_env.plants.cycle`): cell lengths
#: (km), each cell's segment, detector weights, each segment's free-flow speed (km/h), per ramp the
#: saturation flow (veh/h), the override threshold and the storage (veh).
SHARED_STATIC = ("length", "cell_segment", "detector_weights", "segment_free_speed", "saturation_vehph", "override_veh",
                 "storage_veh")


@dataclass
class CycleOutput:
    """What one cycle produced, arrays over (scenario, ...); buffers reused from cycle to cycle.

    The kernel reads them by name (:data:`CycleArrays`). Per segment (detector): ``occupancy_pct``,
    ``flow_vehph``, ``speed_kmh``. Per cell: ``cell_occupancy_pct``, ``window_inflow_vehph`` (inflow
    averaged over the breakdown window). Per ramp: ``ramp_demand_vehph`` (arrivals), ``ramp_flow_vehph``
    (into the motorway), ``queue_veh`` (end of cycle), ``queue_max_veh``, ``above_storage_s``,
    ``green_s`` (applied), ``override``. ``origin_queue_veh``; ``tts_vehh``: columns [mainline,
    origin queue, ramp 1, ...] (veh h); ``tts_total_vehh`` (their sum); ``ttd_vehkm`` (veh km);
    ``excess_vehh``: veh h of ramp queue above storage (all ramps).
    """

    occupancy_pct: np.ndarray
    flow_vehph: np.ndarray
    speed_kmh: np.ndarray
    cell_occupancy_pct: np.ndarray
    window_inflow_vehph: np.ndarray
    ramp_demand_vehph: np.ndarray
    ramp_flow_vehph: np.ndarray
    queue_veh: np.ndarray
    queue_max_veh: np.ndarray
    above_storage_s: np.ndarray
    green_s: np.ndarray
    override: np.ndarray
    origin_queue_veh: np.ndarray
    tts_vehh: np.ndarray
    tts_total_vehh: np.ndarray
    ttd_vehkm: np.ndarray
    excess_vehh: np.ndarray

    @classmethod
    def empty(cls, n: int, n_seg: int, n_cells: int, n_ramps: int) -> "CycleOutput":
        z = np.zeros
        seg, cell, ramp = (n, n_seg), (n, n_cells), (n, n_ramps)
        return cls(z(seg), z(seg), z(seg), z(cell), z(cell), z(ramp), z(ramp), z(ramp), z(ramp), z(ramp), z(ramp),
                   z(ramp, dtype=bool), z(n), z((n, 2 + n_ramps)), z(n), z(n), z(n))

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The buffers as the kernel's named tuple (:data:`CycleArrays`)."""
        return CycleArrays(*(getattr(self, f.name) for f in fields(self)))


#: The cycle outputs by name, the kernel's view of :class:`CycleOutput` (generated from its fields).
CycleArrays = namedtuple("CycleArrays", [f.name for f in fields(CycleOutput)])


class Plant:
    """One plant's physics behind the simulator (module docstring); built per simulator from its
    network and :class:`~ramp_env.plants.simulator.SimConfig`. Shared static facts: ``override_veh`` (the
    queue override threshold per ramp, inf: none), ``storage_veh``, ``saturation_vehph`` (per ramp)."""

    name: ClassVar[str]
    Params: ClassVar[type]
    kernels: ClassVar[tuple[Any, Any]]

    def __init__(self, network: Network, config: SimConfigView):
        self.network, self.config, self.params = network, config, config.params
        nr = len(network.onramps)
        self.override_veh = (np.full(nr, np.inf) if config.override_fraction is None
                             else config.override_fraction * network.storage_veh)
        self.storage_veh = network.storage_veh
        self.saturation_vehph = np.array([r.saturation_flow_vehph for r in network.onramps], float)

    @classmethod
    def check(cls, config: SimConfigView) -> None:
        """Raise ValueError naming a parameter of ``config.params`` that does not fit the rest of ``config``."""

    def static(self) -> tuple:
        """The static arrays of the kernel's argument (the plant's ``Static`` named tuple)."""
        raise NotImplementedError

    def constants(self, signal: tuple) -> tuple:
        """The numbers of the kernel's argument (the plant's ``Consts``): ``signal`` (the
        :data:`SIGNAL_CONSTS`), then the plant's own."""
        raise NotImplementedError

    def breakdown_fractions(self, rng: np.random.Generator | None, n: int) -> np.ndarray:
        """The day's ``n`` breakdown flows (fractions of capacity) drawn from ``rng`` after the demand day."""
        raise NotImplementedError

    def start_day(self, sim: SimulatorView, idx: np.ndarray, rho: np.ndarray, q_in: np.ndarray) -> None:
        """Adjust the free-flow start ``rho`` (veh/km, rows ``idx``, carrying inflows ``q_in`` veh/h) to
        the plant's own equilibrium, in place, and set the plant's other state of rows ``idx``."""

    def set_initial_state(self, sim: SimulatorView, i: int, initial, rho_vehpkmpl: np.ndarray) -> None:
        """The plant's state of scenario slot ``i`` beyond densities, from a scenario's initial state."""

    def equilibrium_curves(self) -> dict[str, np.ndarray]:
        """Per segment: critical density (veh/km/lane), capacity (veh/h/lane), free-flow speed and speed
        at capacity (km/h) of the plant's equilibrium curve (default: the segments' diagrams)."""
        d = self.network.diagrams
        rc = np.array([x.critical_occupancy_pct for x in d]) / 100.0 / VEHICLE_LENGTH_KM
        vf = np.array([x.free_speed_kmh for x in d])
        vc = np.array([float(x.speed(x.critical_occupancy_pct)) for x in d])
        return {"critical_density": rc, "capacity": rc * vc, "free_speed": vf, "speed_at_capacity": vc}


def check_range(name: str, value, low: float, high: float) -> None:
    """ValueError naming ``name`` unless ``value`` is a finite number in [``low``, ``high``]."""
    if not (isinstance(value, (int, float, np.number)) and math.isfinite(value) and low <= value <= high):
        raise ValueError(f"{name} must be in [{low}, {high}], got {value!r}")
