"""A plain-torch policy (no stable-baselines3) scored like any method:

    ramp-env score --policy examples/score_your_own/torch_mlp.py:make --tasks nominal

A small MLP from the observation to the normalised greens ([-1, 1] per ramp, the env's default
action). Its weights come from the file named by ``RAMP_ENV_TORCH_WEIGHTS`` (a ``state_dict`` saved
with ``torch.save``) or, without it, from ``torch.manual_seed(0)``: train it with any loop you like.
The network runs one day at a time, so a day's actions do not depend on how many days are scored
beside it (a float32 network's output moves in its last bit with the batch's size).
"""

from __future__ import annotations

import os

import numpy as np
import torch


def mlp(n_in: int, n_out: int, hidden: int = 32) -> torch.nn.Module:
    """observation -> tanh-bounded action."""
    return torch.nn.Sequential(torch.nn.Linear(n_in, hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, n_out),
                               torch.nn.Tanh())


class TorchActor:
    def __init__(self, view, weights: str | None = None):
        torch.manual_seed(0)
        self.net = mlp(view.single_observation_space.shape[0], view.single_action_space.shape[0])
        if weights:
            self.net.load_state_dict(torch.load(weights, map_location="cpu"))
        self.net.eval()

    @torch.no_grad()
    def act(self, observations: np.ndarray, infos: dict) -> np.ndarray:
        rows = [self.net(torch.as_tensor(row, dtype=torch.float32)[None]) for row in observations]
        return torch.cat(rows).numpy()


def make(view) -> TorchActor:
    """The factory ``ramp-env score --policy FILE:make`` calls with the task's view (agents.registry.MethodView)."""
    return TorchActor(view, os.environ.get("RAMP_ENV_TORCH_WEIGHTS"))
