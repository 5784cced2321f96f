"""Env throughput against Gymnasium's CartPole in the same run; prints JSON.

    python benchmarks/bench_env.py [--seconds 3] [--ppo-steps 20000] [--skip-ppo]

* single env through ``gym.make`` (steps/s) and the ratio to CartPole-v1 through ``gym.make``;
* native vector env at N = 1, 64, 1024 (env-steps/s), CartPole's native vector env at 1024,
  Gymnasium's SyncVectorEnv of our env at 64;
* SB3 PPO training throughput (timesteps/s) with our VecEnv and with DummyVecEnv of the single
  env, same number of envs: SB3 default hyperparameters (8 envs) and a large-batch preset (256 envs).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import ramp_env  # noqa: F401  (registers the ids)

ID = "ramp_env/RampMetering-v0"


def single_steps_per_s(env_id: str, seconds: float) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(256)]
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(actions[steps % 256])
        steps += 1
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector_steps_per_s(make, n: int, seconds: float) -> float:
    venv = make(n)
    venv.reset(seed=0)
    actions = [venv.action_space.sample() for _ in range(16)]
    venv.step(actions[0])
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        venv.step(actions[steps % 16])
        steps += 1
    venv.close()
    return steps * n / (time.perf_counter() - t0)


def ppo_timesteps_per_s(make_venv, n_envs: int, total: int, **ppo_kwargs) -> float:
    from stable_baselines3 import PPO

    venv = make_venv(n_envs)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", verbose=0, **ppo_kwargs)
    model.learn(total_timesteps=min(total, 2 * model.n_steps * n_envs) // 4)  # warm-up: compile, allocate
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, reset_num_timesteps=True)
    return total / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per case (s)")
    ap.add_argument("--ppo-steps", type=int, default=20000, help="PPO timesteps per training measurement")
    ap.add_argument("--skip-ppo", action="store_true", help="skip the PPO measurements")
    args = ap.parse_args()
    out: dict = {}
    cart = single_steps_per_s("CartPole-v1", args.seconds)
    ours = single_steps_per_s(ID, args.seconds)
    out["single"] = {"cartpole_steps_per_s": round(cart), "ramp_env_steps_per_s": round(ours),
                     "ratio_to_cartpole": round(ours / cart, 3), "target_ratio": 0.3}
    native = lambda n: gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point")  # noqa: E731
    vec = {f"native_N{n}_env_steps_per_s": round(vector_steps_per_s(native, n, args.seconds)) for n in (1, 64, 1024)}
    vec["cartpole_native_N1024_env_steps_per_s"] = round(vector_steps_per_s(
        lambda n: gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"), 1024, args.seconds))
    vec["sync_vector_env_N64_env_steps_per_s"] = round(vector_steps_per_s(
        lambda n: gym.make_vec(ID, num_envs=n, vectorization_mode="sync"), 64, args.seconds))
    vec["target_native_N1024"] = 1_000_000
    out["vector"] = vec
    if not args.skip_ppo:
        from stable_baselines3.common.env_util import make_vec_env

        from ramp_env.sb3_vec_env import RampMeteringVecEnv

        dummy = lambda n: make_vec_env(ID, n_envs=n, seed=0)  # noqa: E731
        batched = lambda n: RampMeteringVecEnv(n, step_infos=False)  # noqa: E731
        large = {"n_steps": 64, "batch_size": 4096, "n_epochs": 4}
        out["ppo_timesteps_per_s"] = {
            "default_8envs_ramp_vecenv": round(ppo_timesteps_per_s(batched, 8, args.ppo_steps)),
            "default_8envs_dummyvecenv": round(ppo_timesteps_per_s(dummy, 8, args.ppo_steps)),
            "large_batch_256envs_ramp_vecenv": round(ppo_timesteps_per_s(batched, 256, 4 * args.ppo_steps, **large)),
            "large_batch_256envs_dummyvecenv": round(ppo_timesteps_per_s(dummy, 256, 4 * args.ppo_steps, **large)),
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
