"""The shared per-ramp policy (agents.shared_policy): its SB3 VecEnv over the PettingZoo face, its
actor on the harness's vector env, a tiny training run that acts zero-shot on another motorway; and
the recurrent algorithm through the same harness."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from agents.evaluation import run_task
from agents.registry import resolve_policy
from agents.rollout import Policy
from agents.per_ramp_vec_env import PerRampVecEnv
from agents.shared_policy import FACE, SharedActor, task_envs, train_shared
from agents.training import train
from ramp_env.envs.parallel_env import RampMeteringParallelEnv
from ramp_env.suite import get_task

OPTIONS = {"action": "setpoint", "history_cycles": 2}


class LocalRule:
    """A deterministic stand-in for a trained model: each row's action from its own local view."""

    def predict(self, obs, deterministic=True, **_):
        return np.clip(4.0 * obs[:, :3].mean(1, keepdims=True) - 1.0, -1.0, 1.0).astype(np.float32), None


def _days(*days):
    return lambda: iter(days)


def test_rows_are_every_agent_and_an_episode_end_resets_to_the_next_day():
    venv = task_envs(["nominal", "corridor"], 1, OPTIONS, lambda k, j: _days(100 + k, 200 + k))
    assert venv.num_envs == 3 + 10
    obs = venv.reset()
    fresh = RampMeteringParallelEnv(**get_task("corridor").env_options(**OPTIONS), **FACE)
    np.testing.assert_array_equal(obs[3:], np.stack(list(fresh.reset(seed=101)[0].values())))
    for step in itertools.count(1):
        obs, rewards, dones, infos = venv.step(np.zeros((venv.num_envs, 1), np.float32))
        if dones.any():
            break
    assert step == 360 and dones.all() and all("terminal_observation" in i for i in infos)
    assert [i["task"] for i in infos] == ["nominal"] * 3 + ["corridor"] * 10
    np.testing.assert_array_equal(obs[3:], np.stack(list(fresh.reset(seed=201)[0].values())))
    assert np.all(rewards[:3] == rewards[0])  # the shared reward


def test_agents_with_other_spaces_are_refused_by_name():
    a = RampMeteringParallelEnv(**get_task("nominal").env_options(**OPTIONS), **FACE)
    b = RampMeteringParallelEnv(**get_task("nominal").env_options(action="setpoint"), **FACE)
    with pytest.raises(ValueError, match="task 'other', agent 'R1'"):
        PerRampVecEnv([a, b], [_days(1), _days(1)], ["nominal", "other"])


@pytest.mark.parametrize("task, scope", [("nominal", "local"), ("corridor", "local"), ("corridor", "neighbours")])
def test_the_actor_on_the_vector_env_acts_as_the_model_on_each_agents_local_view(task, scope):
    """Bit for bit the PettingZoo face's trajectory: the actor cuts out each agent's entries."""
    face_options = {**FACE, "observation_scope": scope}
    policy = Policy("rule", OPTIONS, lambda venv, seeds: SharedActor(LocalRule(), lambda o: o, venv, face_options))
    records, _ = run_task(policy, task, [3])
    face = RampMeteringParallelEnv(**get_task(task).env_options(**OPTIONS), **face_options)
    obs, _ = face.reset(seed=3)
    while face.agents:
        rows = np.stack([obs[a] for a in face.possible_agents])
        action = LocalRule().predict(rows)[0]
        obs, _, _, _, info = face.step({a: action[r] for r, a in enumerate(face.possible_agents)})
    assert records[0]["tts"] == info["R1"]["kpis"]["tts_vehh"]


@pytest.mark.slow
@pytest.mark.parametrize("scope", ["local", "neighbours"])
def test_tiny_shared_training_writes_a_model_that_runs_on_a_motorway_it_never_saw(tmp_path, scope):
    out = train_shared(["nominal", "light"], 2000, tmp_path / "shared", copies=1, eval_days_per_task=1,
                       eval_every_steps=1000, progress_bar=False, scope=scope)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["face"] == "per-ramp" and meta["tasks"] == ["nominal", "light"] and meta["n_envs"] == 6
    assert meta["observation_scope"] == scope
    policy = resolve_policy(str(out), "nominal")
    first, _ = run_task(policy, "corridor", [0, 1])
    again, _ = run_task(policy, "corridor", [0, 1])
    assert [r["tts"] for r in first] == [r["tts"] for r in again] and first[0]["tts"] > 0


@pytest.mark.slow
def test_a_recurrent_model_trains_and_runs_through_the_same_harness(tmp_path):
    out = train("nominal", 500, "fast", tmp_path / "rppo", eval_episodes=1, eval_every_steps=10_000, progress_bar=False,
                algo="recurrent-ppo", ppo_overrides={"n_steps": 8, "batch_size": 128, "n_epochs": 1,
                                                     "policy_kwargs": {"lstm_hidden_size": 8}})
    assert json.loads((out / "meta.json").read_text())["algo"] == "recurrent-ppo"
    records, _ = run_task(str(out), "nominal", [0, 1])
    again, _ = run_task(str(out), "nominal", [0, 1])
    assert [r["tts"] for r in records] == [r["tts"] for r in again]
    with pytest.raises(ValueError, match="algo: unknown value 'dqn'.*recurrent-ppo.*sac.*td3"):
        train("nominal", 10, "fast", tmp_path / "x", algo="dqn")
