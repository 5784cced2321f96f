"""A saved model's actions, the same for an episode whatever runs beside it."""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution, StateDependentNoiseDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy


def actor_modules(policy) -> list[th.nn.Module] | None:
    """The torch modules of a flat-Box SB3 policy's deterministic actor, in order: a feed-forward
    Gaussian actor-critic's (PPO: its mean, unsquashed), SAC's (the mean, then tanh: its squashed
    Gaussian's mode) or TD3's (ending in tanh); None for any other policy (recurrent, image, dict spaces)."""
    if (not isinstance(getattr(policy, "action_space", None), spaces.Box)
            or not isinstance(policy.observation_space, spaces.Box) or len(policy.observation_space.shape) != 1):
        return None
    if type(policy) is ActorCriticPolicy:
        if (policy.squash_output or not isinstance(policy.pi_features_extractor, FlattenExtractor)
                or not isinstance(policy.mlp_extractor, MlpExtractor)
                or type(policy.action_dist) not in (DiagGaussianDistribution, StateDependentNoiseDistribution)):
            return None
        return [*policy.mlp_extractor.policy_net, policy.action_net]
    if type(policy) in (SACPolicy, TD3Policy) and isinstance(policy.actor.features_extractor, FlattenExtractor):
        actor = policy.actor
        return [*actor.latent_pi, actor.mu, th.nn.Tanh()] if type(policy) is SACPolicy else [*actor.mu]
    return None


def actor_chain(model) -> Callable[[th.Tensor], np.ndarray] | None:
    """The deterministic actor of an SB3 feed-forward model on flat Box spaces (:func:`actor_modules`)
    as one function of a float32 (rows, features) tensor to its actions: the modules ``model.predict``
    runs and its last step (a squashed actor's rescale onto the action space, else the clip to it),
    without its per-call checks and distribution objects (a Gaussian's mode is its mean, so the same
    bits). None for any other model: :func:`predict_rows` then calls ``model.predict``."""
    policy = getattr(model, "policy", None)
    modules = actor_modules(policy)
    if modules is None:
        return None
    space = policy.action_space
    finish = policy.unscale_action if policy.squash_output else lambda a: np.clip(a, space.low, space.high)

    def actor(x: th.Tensor) -> np.ndarray:
        for m in modules:
            x = m(x)
        return finish(x.numpy().reshape(-1, *space.shape))

    policy.set_training_mode(False)
    return actor


def predict_rows(model, obs: np.ndarray, state: tuple[np.ndarray, ...] | None = None,
                 episode_start: np.ndarray | None = None) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
    """``model.predict(obs, state, episode_start, deterministic=True)`` one row at a time: a
    network's float32 output can move in its last bit with the batch's size (the BLAS kernel
    depends on the shape), and one episode's actions must not depend on how many run beside it.
    Each row is copied first: a layer with few outputs (a linear actor's 3) gave results that
    moved in the last bit with where the row sat in memory.
    ``state``: a recurrent model's (layers, rows, units) arrays, split and joined by row.
    A feed-forward policy (PPO's Gaussian, SAC's, TD3's) runs its actor's modules row by row
    (:func:`actor_chain`, the same bits as ``predict``, about ten times faster)."""
    actor = actor_chain(model) if state is None else None
    if actor is not None:
        space = model.policy.action_space
        x = th.as_tensor(np.asarray(obs).reshape(-1, *model.policy.observation_space.shape)).float()
        out = np.empty((x.shape[0], *space.shape), dtype=np.float32)
        with th.no_grad():
            for i in range(x.shape[0]):
                # a copy: a narrow layer's BLAS result can move with the row's alignment in the batch
                out[i] = actor(x[i:i + 1].clone())[0]
        return out, None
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
