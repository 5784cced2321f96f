"""Env throughput against Gymnasium's CartPole in the same run; prints JSON.

    python benchmarks/bench_env.py [--seconds 3] [--ppo-steps 20000]

* single env through ``gym.make`` (steps/s) and its ratio to CartPole-v1 through ``gym.make``, in
  alternating bursts (medians);
* native vector env at N = 1, 64, 1024 (env-steps/s), CartPole's native vector env at 1024,
  Gymnasium's SyncVectorEnv of our env at 64; the N = 1024 rate on one numba thread, and the CTM
  kernel's alone, each with its ratio to the bare Godunov sweep's scenario-cycles/s on one thread
  (``benchmarks/bench_layout.py``'s bound: the interface loop alone, no ramps, books or
  measurements), in three interleaved rounds of the thread's CPU time (medians); the JSON's
  ``work_per_step`` says what one unit of each rate does;
* SB3 PPO training throughput (timesteps/s) with our VecEnv and with DummyVecEnv of the single
  env at the same number of envs: SB3's default hyperparameters on 8 envs, and a large-batch
  setting on 256 envs (``--ppo-steps 0`` skips these).
"""

from __future__ import annotations

import argparse
import json

from agents.bench import env_report

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per case (s)")
    ap.add_argument("--ppo-steps", type=int, default=20000, help="PPO timesteps per training measurement (0: skip)")
    args = ap.parse_args()
    print(json.dumps(env_report(args.seconds, args.ppo_steps), indent=2))
