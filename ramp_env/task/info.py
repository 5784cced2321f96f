"""The env's ``info`` entries (see :class:`ramp_env.envs.env.RampMeteringEnv`): their layout, read from
the task's measurements.

Every entry but ``override`` is a column or a run of columns of the measurements' float block
(:attr:`ramp_env.task.measurements.MeasurementBlock.floats`): each step copies the slots' rows of the
block's span of those columns, and ``override``, into new arrays, and the info dicts hold views of
those copies (new every step, so an info kept by the caller never changes), scalars as NumPy
float64 (a ``float`` subclass with a ``dtype``, which clients such as torchrl read), ``override``
as booleans. One definition of the values for every env face.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ramp_env.task.measurements import FLOATS, MeasurementBlock

_KIND = dict(FLOATS, override="ramp")

#: Entries in info order: (name, "segment" | "ramp" | "scalar"), each the task's measurement of that name.
ENTRIES = tuple((name, _KIND[name]) for name in (
    "time_h", "occupancy_pct", "speed_kmh", "flow_vehph", "ramp_demand_vehph", "ramp_flow_vehph", "queue_veh", "queue_m",
    "green_s", "override", "origin_queue_veh", "vehicles", "entered", "exited"))


def _shifted(col: slice | int, lo: int) -> slice | int:
    """The column(s) ``col`` of a block, in the block's columns from ``lo`` on."""
    return col - lo if isinstance(col, int) else slice(col.start - lo, col.stop - lo)


class InfoBlock:
    """The info entries of a task's slots, from its measurements (updated in place)."""

    def __init__(self, measured: MeasurementBlock) -> None:
        self._m = measured
        cols = {name: measured.columns[name] for name, _ in ENTRIES if name != "override"}
        edges = [(c, c + 1) if isinstance(c, int) else (c.start, c.stop) for c in cols.values()]
        lo, hi = min(a for a, _ in edges), max(b for _, b in edges)
        self._span = slice(lo, hi)
        # the entries before and after override (the one boolean entry), with their columns in the span
        names = [name for name, _ in ENTRIES]
        at = names.index("override")
        self._before = [(name, _shifted(cols[name], lo)) for name in names[:at]]
        self._after = [(name, _shifted(cols[name], lo)) for name in names[at + 1:]]

    def row(self, i: int) -> dict[str, Any]:
        """Slot ``i``'s entries: a new dict, vectors as new arrays, scalars as NumPy float64."""
        row = self._m.floats[i, self._span].copy()
        info = {name: row[col] for name, col in self._before}
        info["override"] = self._m.override[i].copy()
        for name, col in self._after:
            info[name] = row[col]
        return info

    def arrays(self) -> dict[str, np.ndarray]:
        """Every slot's entries, as new arrays over slots."""
        block = self._m.floats[:, self._span].copy()
        info = {name: block[:, col] for name, col in self._before}
        info["override"] = self._m.override.copy()
        for name, col in self._after:
            info[name] = block[:, col]
        return info
