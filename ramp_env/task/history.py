"""A batched ring buffer of the last ``k`` observation rows per slot (the ``history_cycles`` option).

Owned by the task, so every env face stacks the same way (frame-stack wrappers differ: SB3 pads
with zeros, Gymnasium repeats the reset row), and autoresets go through :meth:`History.reset`.
"""

from __future__ import annotations

import numpy as np


class History:
    """Last ``k`` rows of width ``width`` per slot, ``(n, k, width)``, oldest first (``k``: the
    ``history_cycles`` option, checked by :class:`ramp_env.task.config.EnvConfig`)."""

    def __init__(self, n: int, k: int, width: int):
        self.rows = np.zeros((n, int(k), width))

    def reset(self, idx: np.ndarray, first: np.ndarray) -> None:
        """Start slots ``idx`` over, every row the episode's first row ``first`` (len(idx), width)."""
        self.rows[idx] = first[:, None, :]

    def push(self, rows: np.ndarray, active: np.ndarray | None = None) -> None:
        """Append one row per slot (n, width), dropping the oldest; only where ``active``."""
        if active is None:
            self.rows[:, :-1] = self.rows[:, 1:]
            self.rows[:, -1] = rows
        else:
            idx = np.flatnonzero(active)
            self.rows[idx, :-1] = self.rows[idx, 1:]
            self.rows[idx, -1] = rows[idx]

    def flat(self) -> np.ndarray:
        """(n, k * width), oldest row first."""
        return self.rows.reshape(self.rows.shape[0], -1)
