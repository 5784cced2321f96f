"""stable-baselines3 (PPO, SAC, env checker, Monitor / VecMonitor), sb3-contrib's RecurrentPPO and
rl-zoo3's command from docs/training.md, as they come; the env's KPIs stay reachable beside ``episode``."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecMonitor

import ramp_env
from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

ID = "ramp_env/RampMetering-v2"
H = ramp_env.HORIZON_CYCLES
ROOT = Path(__file__).resolve().parents[2]


class _EndedEpisodes(BaseCallback):
    """The infos of the steps that ended an episode, as a user's callback sees them."""

    def __init__(self):
        super().__init__()
        self.ended: list[dict] = []

    def _on_step(self) -> bool:
        self.ended += [info for info, done in zip(self.locals["infos"], self.locals["dones"]) if done]
        return True


def test_sb3_env_checker_passes():
    check_env(gym.make(ID).unwrapped)


def test_ppo_on_make_vec_env_with_monitor_keeps_the_kpis():
    venv = make_vec_env(ID, n_envs=2, seed=0)  # each env in a Monitor
    seen = _EndedEpisodes()
    model = PPO("MlpPolicy", venv, n_steps=180, batch_size=120, n_epochs=2, seed=0, device="cpu")
    model.learn(2 * H, callback=seen)
    assert len(model.ep_info_buffer) == 2 and all(ep["l"] == H for ep in model.ep_info_buffer)
    assert len(seen.ended) == 2
    for info in seen.ended:
        assert set(info["episode"]) == {"r", "l", "t"} and info["kpis"]["cycles"] == H
        assert info["episode"]["r"] == pytest.approx(-0.1 * info["kpis"]["tts_vehh"], rel=1e-6)


def test_sac_on_the_batched_vec_env_in_vec_monitor_keeps_the_kpis():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "already wrapped in a Monitor" warning
        venv = VecMonitor(RampMeteringVecEnv(2, max_episode_steps=60))
    venv.seed(0)
    seen = _EndedEpisodes()
    model = SAC("MlpPolicy", venv, learning_starts=60, batch_size=64, policy_kwargs={"net_arch": [32, 32]},
                seed=0, device="cpu")
    model.learn(240, callback=seen)
    assert len(model.ep_info_buffer) == 4 and all(ep["l"] == 60 for ep in model.ep_info_buffer)
    assert len(seen.ended) == 4 and all(i["kpis"]["cycles"] == 60 and i["TimeLimit.truncated"] for i in seen.ended)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the evaluation finds the VecMonitor: no "not wrapped" warning
        mean, _ = evaluate_policy(model, venv, n_eval_episodes=2)
    assert mean < 0


def test_sb3_contrib_recurrent_ppo_on_the_batched_vec_env():
    venv = VecMonitor(RampMeteringVecEnv(2, max_episode_steps=50))
    venv.seed(1)
    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu",
                        policy_kwargs={"lstm_hidden_size": 16, "net_arch": [16]})
    model.learn(256)
    assert len(model.ep_info_buffer) >= 4 and all(ep["l"] == 50 for ep in model.ep_info_buffer)
    obs = venv.reset()
    action, state = model.predict(obs, state=None, episode_start=np.ones(2, bool))
    assert action.shape == (2, 3) and state[0].shape[1] == 2


def test_rl_zoo3_command_from_the_docs(tmp_path):
    page = (ROOT / "docs" / "training.md").read_text()
    m = re.search(r"`pip install rl_zoo3 && (python -m rl_zoo3\.train [^`]+)`", page)
    assert m, "docs/training.md has no rl_zoo3 command"
    argv = shlex.split(m.group(1))
    argv[argv.index("--log-folder") + 1] = str(tmp_path)  # the page's command, shortened to one update
    argv += ["-n", "720", "--hyperparams", "n_envs:2", "n_steps:360", "batch_size:360", "--eval-freq", "-1"]
    done = subprocess.run([sys.executable, *argv[1:]], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert re.search(r"ep_len_mean\s*\|\s*360", done.stdout)
    assert list(tmp_path.glob("ppo/ramp_env-RampMetering-v2_1/*.zip"))
