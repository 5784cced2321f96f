"""A saved model's actions, the same for an episode whatever runs beside it."""

from __future__ import annotations

import numpy as np


def predict_rows(model, obs: np.ndarray, state: tuple[np.ndarray, ...] | None = None,
                 episode_start: np.ndarray | None = None) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
    """``model.predict(obs, state, episode_start, deterministic=True)`` one row at a time: a
    network's float32 output can move in its last bit with the batch's size (the BLAS kernel
    depends on the shape), and one episode's actions must not depend on how many run beside it.
    ``state``: a recurrent model's (layers, rows, units) arrays, split and joined by row."""
    actions, states = [], []
    for i in range(obs.shape[0]):
        row_state = None if state is None else tuple(s[:, i:i + 1] for s in state)
        start = None if episode_start is None else episode_start[i:i + 1]
        action, row_state = model.predict(obs[i:i + 1], state=row_state, episode_start=start, deterministic=True)
        actions.append(action)
        states.append(row_state)
    joined = None if states[0] is None else tuple(np.concatenate([s[k] for s in states], axis=1)
                                                  for k in range(len(states[0])))
    return np.concatenate(actions), joined
