"""What the action and observation kinds read of the task (:class:`ramp_env.task.metering.MeteringTask`):
a typing protocol, so that those kinds depend on these facts, not on the task module."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ramp_env.task.measurements import MeasurementBlock
from ramp_env.road.network import Network


class TaskView(Protocol):
    """The task's facts a kind reads: ``n`` slots, ``n_ramps``, the green bounds (s), the cycle (s),
    the horizon (cycles), the network, the last cycle's measurements, and per ramp its measurement
    segment's index, critical occupancy (%) and free-flow speed (km/h), and its saturation flow (veh/h)."""

    n: int
    n_ramps: int
    green_min: float
    green_max: float
    cycle_s: float
    measured: MeasurementBlock
    ramp_segment: np.ndarray
    ramp_critical_pct: np.ndarray
    ramp_free_speed_kmh: np.ndarray
    ramp_saturation_vehph: np.ndarray

    @property
    def horizon(self) -> int: ...

    @property
    def network(self) -> Network: ...
