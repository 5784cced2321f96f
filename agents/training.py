"""PPO training (stable-baselines3) on the batched SB3 VecEnv, into a model folder (loaded by
:mod:`agents.model_folder`); RecurrentPPO, SAC and TD3 the same way (:data:`OFF_POLICY`).

A trained model folder holds ``model.zip`` (the PPO policy), ``vecnormalize.pkl`` (observation
statistics) and ``meta.json`` (scenario, env options, preset, timesteps, seed, wall time), plus
``checkpoints/``, ``eval/evaluations.npz`` (validation learning curve) and TensorBoard logs under
``tb/`` when tensorboard is installed. With ``select="best"`` (default) ``model.zip`` is the
checkpoint with the lowest validation TTS (model selection on validation days, never test days)
and its observation statistics; ``last_model.zip`` is where training ended.

While it runs, every validation leaves two scorable model folders, ``best/`` (the best so far)
and ``last/`` (the model at that validation), each with its ``meta.json`` (``"complete": false``);
the top-level ``model.zip`` and ``meta.json`` appear when training ends, so a folder without them
is an unfinished run (scoring it says so). ``resume=True`` (``ramp-env train --resume``) continues
an unfinished run from ``last/``: its model, optimizer and observation statistics, the step count,
the best validation so far, and training days drawn after the ones already used (the same seed's
stream of days, continued; not bit for bit the uninterrupted run: the rollout in flight at the
interruption is lost).

Seeds: training episodes draw their demand days from ``agents.seeds.TRAIN`` (one new day per
episode), the evaluation callback uses the first days of ``agents.seeds.VALIDATION``; test
seeds (``agents.seeds.TEST``) are never seen in training.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agents import files, seeds as seed_ranges
from agents.model_folder import ALGORITHMS, TRAIN_ENV_OPTIONS, algorithm_class

if TYPE_CHECKING:
    from agents.residual import ResidualSpec

PRESETS: dict[str, dict[str, Any]] = {
    # SB3's PPO defaults (n_steps 2048, batch 64, 10 epochs, lr 3e-4, gamma 0.99) on 8 envs
    "default": {"n_envs": 8, "env": {}, "ppo": {}},
    # the batched env's preset: many envs, large batches, few epochs, a longer horizon
    "fast": {"n_envs": 64, "env": {}, "ppo": {"n_steps": 90, "batch_size": 1440, "n_epochs": 5, "gamma": 0.995,
                                              "gae_lambda": 0.95, "learning_rate": 3e-4, "ent_coef": 0.0}},
    # the shipped agents' setting, from the search of scripts/tune_ppo.py on validation days
    # (docs/ppo_search.md, docs/ppo_search_round2.md): occupancy setpoints for an inner ALINEA,
    # the no-metering reward baseline, 4 cycles of history, whole-episode rollouts, gSDE, lr 1e-4
    "setpoint": {"n_envs": 64, "env": {"action": "setpoint", "reward_baseline": "no-metering", "history_cycles": 4},
                 "ppo": {"n_steps": 360, "batch_size": 5760, "n_epochs": 10, "gamma": 0.999, "gae_lambda": 0.98,
                         "learning_rate": 1e-4, "use_sde": True, "sde_sample_freq": -1,
                         "policy_kwargs": {"log_std_init": -1.0}}},
}

#: The off-policy algorithms' keyword arguments: they replace a preset's PPO ones (the preset keeps its
#: env options and envs). Every env step (all the envs at once: 64 transitions on the presets'
#: 64 envs) is followed by 4 gradient steps on batches of 256 from a replay buffer of 1 M
#: transitions (an update per 16 transitions: the gradient steps, not the env, set the wall time),
#: from the first step on (``learning_starts`` 0: the actor's own noisy actions, never SB3's uniform
#: warm-up ones, which for a residual agent are ±7 s corrections); gamma 0.99. SAC tunes its entropy
#: coefficient (SB3's ``auto``); TD3 explores with Gaussian noise of std ``action_noise_std`` in the
#: action's [-1, 1] (drawn per env: :func:`off_policy_kwargs`).
OFF_POLICY: dict[str, dict[str, Any]] = {
    "sac": {"buffer_size": 1_000_000, "batch_size": 256, "learning_starts": 0, "train_freq": 1, "gradient_steps": 4,
            "gamma": 0.99, "learning_rate": 3e-4, "tau": 0.005},
    "td3": {"buffer_size": 1_000_000, "batch_size": 256, "learning_starts": 0, "train_freq": 1, "gradient_steps": 4,
            "gamma": 0.99, "learning_rate": 3e-4, "tau": 0.005, "action_noise_std": 0.1},
}

SELECTIONS = ("best", "last")


def train(scenario: str = "nominal", timesteps: int = 2_000_000, preset: str = "fast", out_dir: str | Path = "runs/ppo",
          seed: int = 0, eval_episodes: int = 20, eval_every_steps: int = 100_000, progress_bar: bool = True,
          env_options: dict[str, Any] | None = None, ppo_overrides: dict[str, Any] | None = None, verbose: int = 0,
          select: str = "best", command: str | None = None, algo: str = "ppo", residual: "ResidualSpec | None" = None,
          actor_warmup_steps: int = 0, resume: bool = False) -> Path:
    """Train PPO (or another of :data:`~agents.model_folder.ALGORITHMS`) on ``scenario``; returns the
    output folder (see the module docstring).

    ``env_options`` and ``ppo_overrides`` replace entries of
    :data:`~agents.model_folder.TRAIN_ENV_OPTIONS` and of the preset (its ``env`` and ``ppo``); ``select``: ship the ``best`` validation checkpoint or the
    ``last`` model; ``command``: the command line, kept in ``meta.json``; ``residual``: train a
    correction to a classical controller's greens (:mod:`agents.residual`; the env action is then
    ``seconds``), kept in ``meta.json`` as ``residual``; ``actor_warmup_steps``, ``resume``: see :func:`fit`.
    """
    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

    n_envs, ppo_kwargs, options = preset_settings(preset, env_options, ppo_overrides, algo)
    options["scenario"] = scenario
    check_run(timesteps, select)
    check_algo(algo, ppo_kwargs, actor_warmup_steps, resume)
    if residual is not None:
        from agents.residual import BASE_ACTION

        options["action"] = BASE_ACTION
    start = seed_ranges.TRAIN.start + seed * 10_000_000
    used = unfinished_run(out_dir, resume).get("training_days_drawn", 0) if resume else 0
    venv = RampMeteringVecEnv(n_envs, step_infos=False, demand_seeds=range(start + used, start + 10_000_000), **options)
    venv.seed(seed)
    eval_days = list(seed_ranges.VALIDATION[:eval_episodes])
    eval_env = RampMeteringVecEnv(len(eval_days), step_infos=False, demand_seeds=eval_days, **evaluation_options(options))
    meta = {"scenario": scenario, "env_options": options, "preset": preset, "seed": seed, "n_envs": n_envs,
            "train_seeds": f"{start}..", "validation_seeds": eval_days, "command": command}
    if residual is not None:
        from agents.residual_vec_env import ResidualVecEnv

        venv, eval_env = ResidualVecEnv(venv, residual), ResidualVecEnv(eval_env, residual)
        meta["residual"] = dataclasses.asdict(residual)
    return fit(venv, eval_env, len(eval_days), ppo_kwargs, out_dir, meta, timesteps=timesteps, seed=seed,
               eval_every_steps=eval_every_steps, progress_bar=progress_bar, verbose=verbose, select=select,
               reward_scale=options.get("reward_scale", 0.1), algo=algo, actor_warmup_steps=actor_warmup_steps,
               resume=resume, days_drawn_before=used)


def unfinished_run(out_dir: str | Path, resume: bool) -> dict[str, Any]:
    """``last/meta.json`` of the unfinished run in ``out_dir`` to resume ({} where ``out_dir`` is
    new); ValueError where resuming finds nothing to resume, or a new run would start beside one."""
    out = Path(out_dir)
    last = out / "last" / "meta.json"
    if resume:
        if (out / "meta.json").is_file() and json.loads((out / "meta.json").read_text()).get("complete", True):
            raise ValueError(f"--resume: {out} holds a finished run (its meta.json): nothing to resume")
        if not last.is_file():
            raise ValueError(f"--resume: no {last} (a run leaves it at its first validation): nothing to resume")
        return json.loads(last.read_text())
    if last.is_file() or (out / "model.zip").is_file():
        raise ValueError(f"{out} holds a run already: --resume continues an unfinished one; or give another --out")
    return {}


def preset_settings(preset: str, env_options: dict[str, Any] | None = None, ppo_overrides: dict[str, Any] | None = None,
                    algo: str = "ppo") -> tuple[int, dict[str, Any], dict[str, Any]]:
    """(number of envs, the algorithm's keyword arguments, env options) of ``preset`` with the overrides
    on top; an off-policy ``algo``'s keyword arguments are its :data:`OFF_POLICY` ones, not the preset's."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; valid: {list(PRESETS)}")
    cfg = PRESETS[preset]
    return (cfg["n_envs"], {**OFF_POLICY.get(algo, cfg["ppo"]), **(ppo_overrides or {})},
            {**TRAIN_ENV_OPTIONS, **cfg["env"], **(env_options or {})})


def check_algo(algo: str, kwargs: dict[str, Any], actor_warmup_steps: int = 0, resume: bool = False) -> None:
    """ValueError naming the field: ``algo`` not one of :data:`~agents.model_folder.ALGORITHMS`; an
    off-policy one with ``actor_warmup_steps`` or ``resume`` (see :func:`fit`); TD3's ``action_noise_std``
    not in (0, 1]."""
    algorithm_class(algo)
    if algo in OFF_POLICY and (actor_warmup_steps or resume):
        raise ValueError(f"algo {algo!r}: actor_warmup_steps and resume are for ppo and recurrent-ppo (an off-policy "
                         "run keeps no replay buffer to resume from, and its critic learns from the first step)")
    if algo == "td3" and "action_noise_std" in kwargs:
        std = kwargs["action_noise_std"]
        if not (isinstance(std, (int, float)) and not isinstance(std, bool) and 0.0 < std <= 1.0):
            raise ValueError(f"action_noise_std: TD3's exploration noise must be in (0, 1] (of the action's [-1, 1]), "
                             f"got {std!r}")


def off_policy_kwargs(algo: str, kwargs: dict[str, Any], venv) -> dict[str, Any]:
    """The SB3 keyword arguments of ``kwargs`` (JSON, as ``meta.json`` keeps them): for ``td3``,
    ``action_noise_std`` (:func:`check_algo`) becomes a Gaussian action noise drawn apart for each
    env of ``venv`` and each action entry (one draw shared by all would explore in lockstep)."""
    if algo != "td3" or "action_noise_std" not in kwargs:
        return kwargs
    from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

    out = dict(kwargs)
    std = out.pop("action_noise_std")
    shape = venv.action_space.shape
    return {**out, "action_noise": VectorizedActionNoise(NormalActionNoise(np.zeros(shape), np.full(shape, float(std))),
                                                         venv.num_envs)}


def check_run(timesteps: int, select: str) -> None:
    """ValueError unless ``timesteps`` >= 1 and ``select`` is one of :data:`SELECTIONS`."""
    if timesteps < 1:
        raise ValueError(f"timesteps must be >= 1, got {timesteps}")
    if select not in SELECTIONS:
        raise ValueError(f"select: unknown value {select!r}; valid: {list(SELECTIONS)}")


def evaluation_options(options: dict[str, Any]) -> dict[str, Any]:
    """The validation env's options: the training ones with the reward -0.1 x TTS (no shaping, no baseline)."""
    return {**options, "congestion_penalty": 0.0, "storage_penalty": 0.0, "reward_baseline": None}


def fit(venv, eval_env, eval_episodes: int, ppo_kwargs: dict[str, Any], out_dir: str | Path, meta: dict[str, Any],
        timesteps: int, seed: int = 0, eval_every_steps: int = 100_000, progress_bar: bool = True, verbose: int = 0,
        select: str = "best", reward_scale: float = 0.1, algo: str = "ppo", actor_warmup_steps: int = 0,
        resume: bool = False, days_drawn_before: int = 0) -> Path:
    """PPO (``algo``: one of :data:`~agents.model_folder.ALGORITHMS`) on the SB3 VecEnv ``venv`` (observations and
    rewards normalised), validated every ``eval_every_steps`` on ``eval_env`` (``eval_episodes``
    episodes, one per row); writes the model folder (module docstring) with ``meta`` and the run's
    facts in ``meta.json``.
    ``actor_warmup_steps``: for the first this many steps only the critic learns (the actor's
    parameters frozen), so that a residual agent's value function knows its base controller's
    returns before the policy moves (PPO's actor-critics only). ``resume``: continue the unfinished run in
    ``out_dir`` from its ``last/`` (module docstring; on-policy runs only: an off-policy run's replay buffer
    is not kept); ``days_drawn_before``: the training days its first part drew. An off-policy residual
    agent's actor starts with its output layer zeroed: the untrained agent is its base controller, bit for bit."""
    check_algo(algo, ppo_kwargs, actor_warmup_steps, resume)
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    class ActorWarmup(BaseCallback):
        """Freezes the actor (its layers, action head and log-std) until ``steps`` timesteps."""

        def __init__(self, steps: int):
            super().__init__()
            self.steps = steps

        def _freeze(self, frozen: bool) -> None:
            policy = self.model.policy
            params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]
            for p in params:
                p.requires_grad_(not frozen)

        def _on_training_start(self) -> None:
            self._freeze(True)

        def _on_rollout_end(self) -> None:
            if self.num_timesteps >= self.steps:
                self._freeze(False)

        def _on_step(self) -> bool:
            return True

    def partial_meta(step: int, **more: Any) -> dict[str, Any]:
        drawn = getattr(raw, "days_drawn", None)  # the training env's days (a per-ramp face has none)
        return {**meta, "algo": algo, "timesteps": int(step), "complete": False,
                "wall_time_s": round(time.perf_counter() - t0 + previous.get("wall_time_s", 0.0), 1), **more,
                **({"training_days_drawn": days_drawn_before + drawn} if drawn is not None else {})}

    class SaveNormalization(BaseCallback):
        """Saves each new best model as ``model.zip``, with the training env's observation statistics and a meta.json."""

        def __init__(self, folder: Path):
            super().__init__()
            self.folder = folder

        def _on_step(self) -> bool:
            self.model.save(self.folder / "model.zip")
            self.model.get_vec_normalize_env().save(str(self.folder / "vecnormalize.pkl"))
            self.best_step = self.num_timesteps
            tts = round(-float(evaluation.best_mean_reward) / reward_scale, 1)
            files.write_json(self.folder / "meta.json", partial_meta(self.num_timesteps, validation_tts_vehh=tts))
            return True

    class SaveLast(BaseCallback):
        """After every validation: the model, its statistics and a meta.json in ``last/`` (scorable, resumable)."""

        def __init__(self, folder: Path):
            super().__init__()
            self.folder = folder

        def _on_step(self) -> bool:
            self.folder.mkdir(exist_ok=True)
            self.model.save(self.folder / "model.zip")
            self.model.get_vec_normalize_env().save(str(self.folder / "vecnormalize.pkl"))
            files.write_json(self.folder / "meta.json", partial_meta(
                self.num_timesteps, best_validation_reward=float(evaluation.best_mean_reward),
                best_timestep=int(getattr(on_best, "best_step", 0))))
            return True

    out = Path(out_dir)
    previous = unfinished_run(out, resume)
    out.mkdir(parents=True, exist_ok=True)
    raw = venv
    n_envs = venv.num_envs
    gamma = ppo_kwargs.get("gamma", 0.99)
    venv = VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True, gamma=gamma)  # VecMonitor: episode returns
    eval_env = VecNormalize(VecMonitor(eval_env), training=False, norm_reward=False)
    eval_freq = max(1, eval_every_steps // n_envs)
    best_dir = out / "best"
    best_dir.mkdir(exist_ok=True)
    on_best = SaveNormalization(best_dir)
    evaluation = EvalCallback(eval_env, n_eval_episodes=eval_episodes, eval_freq=eval_freq, log_path=str(out / "eval"),
                              callback_on_new_best=on_best, deterministic=True,
                              verbose=verbose, callback_after_eval=SaveLast(out / "last"))
    if previous:  # the best validation so far stays the bar a new best must clear
        evaluation.best_mean_reward = previous["best_validation_reward"]
        on_best.best_step = previous["best_timestep"]
    callbacks = [
        CheckpointCallback(save_freq=max(1, 5 * eval_every_steps // n_envs), save_path=str(out / "checkpoints"),
                           name_prefix=algo, save_vecnormalize=True),
        evaluation,
        *([ActorWarmup(actor_warmup_steps)] if actor_warmup_steps > 0 else []),
    ]
    tb = str(out / "tb") if importlib.util.find_spec("tensorboard") else None
    ppo_kwargs = {**ppo_kwargs, "policy_kwargs": {**ALGORITHMS[algo][3], **ppo_kwargs.get("policy_kwargs", {})}}
    if previous:
        venv = VecNormalize.load(str(out / "last" / "vecnormalize.pkl"), venv.venv)
        model = algorithm_class(algo).load(out / "last" / "model.zip", env=venv, device="cpu", tensorboard_log=tb,
                                           verbose=verbose)
    else:
        model = algorithm_class(algo)(ALGORITHMS[algo][2], venv, seed=seed, device="cpu", tensorboard_log=tb,
                                      verbose=verbose, **off_policy_kwargs(algo, ppo_kwargs, venv))
        if algo in OFF_POLICY and "residual" in meta:
            zero_output_layer(model)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=timesteps - model.num_timesteps, callback=callbacks, reset_num_timesteps=not previous,
                    progress_bar=progress_bar and _has_progress_bar())
    except KeyboardInterrupt:
        kept = json.loads((out / "last" / "meta.json").read_text())["timesteps"] if (out / "last" / "meta.json").is_file() else 0
        raise KeyboardInterrupt(f"kept {out / 'last'} ({kept} steps) and {out / 'best'}, both scorable; "
                                f"--resume continues from {kept} steps" if kept else
                                f"no validation had run: nothing kept in {out}") from None
    wall = time.perf_counter() - t0 + previous.get("wall_time_s", 0.0)
    model.save(out / "last_model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    selected = {"model": "last", "timestep": int(model.num_timesteps)}
    if select == "best" and (best_dir / "model.zip").is_file():
        shutil.copyfile(best_dir / "model.zip", out / "model.zip")
        shutil.copyfile(best_dir / "vecnormalize.pkl", out / "vecnormalize.pkl")
        selected = {"model": "best on validation", "timestep": int(on_best.best_step),
                    "validation_tts_vehh": round(-float(evaluation.best_mean_reward) / reward_scale, 1)}
    else:
        shutil.copyfile(out / "last_model.zip", out / "model.zip")
    meta = {**meta, "algo": algo, **({"actor_warmup_steps": actor_warmup_steps} if actor_warmup_steps else {}),
            "timesteps": int(model.num_timesteps), "ppo": ppo_kwargs, "wall_time_s": round(wall, 1),
            "selected": selected, "complete": True, **({"resumed_at": previous["timesteps"]} if previous else {}),
            **({"training_days_drawn": days_drawn_before + raw.days_drawn} if hasattr(raw, "days_drawn") else {})}
    files.write_text(out / "meta.json", json.dumps(meta, indent=2))
    return out


def zero_output_layer(model) -> None:
    """Zero the weights and bias of an SB3 SAC or TD3 actor's last linear layer (its mean's): the
    deterministic action is then 0 for every observation (tanh(0)), as is its target's (TD3)."""
    import torch as th

    for actor in (model.actor, getattr(model, "actor_target", None)):
        if actor is not None:
            head = [m for m in actor.mu.modules() if isinstance(m, th.nn.Linear)][-1]
            with th.no_grad():
                head.weight.zero_()
                head.bias.zero_()


def _has_progress_bar() -> bool:
    return importlib.util.find_spec("tqdm") is not None and importlib.util.find_spec("rich") is not None
