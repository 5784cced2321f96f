"""The env faces over the task: Gymnasium, the native vector env, SB3's VecEnv, PettingZoo."""
