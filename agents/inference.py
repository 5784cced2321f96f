"""A saved model's actions, the same for an episode whatever runs beside it."""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution, StateDependentNoiseDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor


def actor_chain(model) -> Callable[[th.Tensor], th.Tensor] | None:
    """The deterministic actor of an SB3 feed-forward Gaussian actor-critic on flat Box spaces as one
    torch function of a float32 (rows, features) tensor: the modules ``model.predict`` runs, without its
    per-call checks and distribution objects (the Gaussian's mode is its mean, so the same bits).
    None for any other model (recurrent, squashed, image, dict spaces): :func:`predict_rows` then calls
    ``model.predict``."""
    policy = getattr(model, "policy", None)
    if (type(policy) is not ActorCriticPolicy or policy.squash_output
            or not isinstance(policy.action_space, spaces.Box) or not isinstance(policy.observation_space, spaces.Box)
            or len(policy.observation_space.shape) != 1 or not isinstance(policy.pi_features_extractor, FlattenExtractor)
            or not isinstance(policy.mlp_extractor, MlpExtractor)
            or type(policy.action_dist) not in (DiagGaussianDistribution, StateDependentNoiseDistribution)):
        return None
    modules = [*policy.mlp_extractor.policy_net, policy.action_net]

    def actor(x: th.Tensor) -> th.Tensor:
        for m in modules:
            x = m(x)
        return x

    policy.set_training_mode(False)
    return actor


def predict_rows(model, obs: np.ndarray, state: tuple[np.ndarray, ...] | None = None,
                 episode_start: np.ndarray | None = None) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
    """``model.predict(obs, state, episode_start, deterministic=True)`` one row at a time: a
    network's float32 output can move in its last bit with the batch's size (the BLAS kernel
    depends on the shape), and one episode's actions must not depend on how many run beside it.
    ``state``: a recurrent model's (layers, rows, units) arrays, split and joined by row.
    A feed-forward Gaussian policy runs its actor's modules row by row (:func:`actor_chain`, the same
    bits as ``predict``, about ten times faster)."""
    actor = actor_chain(model) if state is None else None
    if actor is not None:
        space = model.policy.action_space
        x = th.as_tensor(np.asarray(obs).reshape(-1, *model.policy.observation_space.shape)).float()
        out = np.empty((x.shape[0], *space.shape), dtype=np.float32)
        with th.no_grad():
            for i in range(x.shape[0]):
                out[i] = actor(x[i:i + 1]).numpy().reshape(space.shape)
        return np.clip(out, space.low, space.high), None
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
