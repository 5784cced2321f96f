"""A hand-written ramp controller scored like any method (docs/getting_started.md, "Score your method"):

    ramp-env score --policy examples/score_your_own/hand_written.py:make --tasks nominal,heavy

``make(view)`` gets what a method may know of the env (``agents.registry.MethodView``: the
spaces, the observation entries, the static road) and returns an actor: ``act(observations,
infos)`` gives every ramp's green for every day of the batch, ``reset(seeds)`` starts the days.
``make.env_options`` asks for the agent-side options it needs (greens in seconds, not [-1, 1]).
"""

from __future__ import annotations

import numpy as np

from ramp_env.task.observations import OCCUPANCY


class LocalFeedback:
    """Each ramp's green (s) from the detector occupancy (%) of the segment it merges into, by the
    integral rule of ALINEA (Papageorgiou et al. 1991): g <- g + K (setpoint - occupancy), with the
    setpoint at ``setpoint_fraction`` of the segment's critical occupancy (field practice: a little
    below capacity)."""

    def __init__(self, view, setpoint_fraction: float = 0.9, gain_s_per_pct: float = 0.5):
        network = view.network
        merges = [network.segments[i] for i in network.ramp_segment_index]
        records = view.observation_records
        self.columns = [next(j for j, e in enumerate(records) if e.feature == OCCUPANCY and e.subject == s.name and not e.lag)
                        for s in merges]
        self.setpoint_pct = np.array([setpoint_fraction * s.diagram.critical_occupancy_pct for s in merges])
        self.low, self.high = view.single_action_space.low, view.single_action_space.high  # s of green
        self.gain = gain_s_per_pct
        self.green = np.empty((0, len(merges)))

    def reset(self, seeds: list[int]) -> None:
        self.green = np.full((len(seeds), len(self.columns)), 0.5 * (self.low + self.high))

    def act(self, observations: np.ndarray, infos: dict) -> np.ndarray:
        occupancy_pct = 100.0 * observations[:, self.columns]
        self.green = np.clip(self.green + self.gain * (self.setpoint_pct - occupancy_pct), self.low, self.high)
        return self.green.astype(np.float32)


def make(view) -> LocalFeedback:
    """The factory ``ramp-env score --policy FILE:make`` calls with the task's view."""
    return LocalFeedback(view)


make.env_options = {"action": "seconds"}
