"""The off-policy algorithms (``--algo sac|td3``): a tiny run saves a model folder that loads and runs
in the harness, the same numbers twice, and the study script (scripts/off_policy_study.py) scores it;
an untrained residual agent is its base controller bit for bit; the fast actor path gives
``model.predict``'s bits; bad choices are refused by name."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.evaluation import run_task
from agents.inference import actor_chain, predict_rows
from agents.model_folder import algorithm_class, load_trained
from agents.residual import ResidualSpec
from agents.training import OFF_POLICY, off_policy_kwargs, train, zero_output_layer
from conftest import load_script
from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

DAYS = [100, 101]
#: A few gradient steps on small batches: the run is about the plumbing, not the learning.
TINY = {"batch_size": 32, "gradient_steps": 1, "buffer_size": 10_000}


def predict_each(model, obs):
    return np.concatenate([model.predict(obs[i:i + 1], deterministic=True)[0] for i in range(obs.shape[0])])


@pytest.mark.slow
def test_a_tiny_sac_run_saves_a_model_folder_the_harness_runs_and_the_study_scores(tmp_path, monkeypatch):
    out = train("nominal", 256, "setpoint", tmp_path / "sac", eval_episodes=1, eval_every_steps=128, progress_bar=False,
                algo="sac", ppo_overrides=TINY)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["algo"] == "sac" and meta["complete"] and meta["timesteps"] == 256
    assert meta["ppo"]["gradient_steps"] == 1 and meta["ppo"]["train_freq"] == OFF_POLICY["sac"]["train_freq"]
    model, _, _ = load_trained(out)
    assert type(model).__name__ == "SAC" and actor_chain(model) is not None
    records, _ = run_task(str(out), "nominal", DAYS)
    again, _ = run_task(str(out), "nominal", DAYS)
    assert [r["tts"] for r in records] == [r["tts"] for r in again] and records[0]["tts"] > 0
    script = load_script("off_policy_study")
    monkeypatch.setattr(script, "DAYS", DAYS)
    rows = {r["policy"]: r for r in script.study("nominal", [out])}
    assert list(rows) == ["no-metering", "hero-tuned", "ppo", "ppo-residual", str(out)]
    assert rows["hero-tuned"]["vs_hero_tuned_pct"] == 0.0 and rows["hero-tuned"]["green_diff_s"] == 0.0
    mine = rows[str(out)]
    assert mine["tts_vehh"] == round(float(np.mean([r["tts"] for r in records])), 1)
    assert (mine["algo"], mine["timesteps"], mine["selected_step"]) == ("sac", 256, meta["selected"]["timestep"])


@pytest.mark.slow
def test_an_untrained_td3_residual_agent_is_its_base_controller_bit_for_bit(tmp_path):
    # no gradient step: the saved actor is the initial one, its output layer zeroed
    out = train("nominal", 128, "setpoint", tmp_path / "td3", eval_episodes=1, eval_every_steps=64, progress_bar=False,
                algo="td3", residual=ResidualSpec(), ppo_overrides={**TINY, "gradient_steps": 0}, select="last")
    assert json.loads((out / "meta.json").read_text())["algo"] == "td3"
    mine = [r["tts"] for r in run_task(str(out), "nominal", DAYS)[0]]
    base = [r["tts"] for r in run_task("hero-tuned", "nominal", DAYS, env_overrides={"action": "seconds"})[0]]
    assert mine == base


def _model(algo: str, **kwargs):
    venv = RampMeteringVecEnv(4, action="normalized", history_cycles=2)
    kwargs = off_policy_kwargs(algo, {**OFF_POLICY[algo], **kwargs}, venv)
    return algorithm_class(algo)("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [16, 16]}, **kwargs)


@pytest.mark.parametrize("algo, kwargs", [("sac", {}), ("sac", {"use_sde": True}), ("td3", {})])
def test_the_fast_actor_path_gives_predicts_bits(algo, kwargs):
    model = _model(algo, **kwargs)
    obs = np.random.default_rng(0).normal(0.0, 3.0, (40, *model.observation_space.shape))  # some far out: tanh saturates
    actions, state = predict_rows(model, obs)
    assert state is None and actor_chain(model) is not None
    expected = predict_each(model, obs)
    assert actions.dtype == expected.dtype and np.array_equal(actions, expected)
    assert np.all(np.abs(actions) <= 1.0) and np.array_equal(predict_rows(model, obs[3:4])[0], actions[3:4])


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_a_zeroed_output_layer_acts_zero(algo):
    model = _model(algo)
    zero_output_layer(model)
    obs = np.random.default_rng(1).normal(0.0, 3.0, (5, *model.observation_space.shape))
    assert np.all(predict_rows(model, obs)[0] == 0.0)


@pytest.mark.parametrize("kwargs, message", [
    ({"algo": "dqn"}, "algo: unknown value 'dqn'; valid: .*'sac', 'td3'"),
    ({"algo": "sac", "actor_warmup_steps": 10}, "algo 'sac': actor_warmup_steps and resume are for ppo"),
    ({"algo": "td3", "resume": True}, "algo 'td3': actor_warmup_steps and resume are for ppo"),
    ({"algo": "td3", "ppo_overrides": {"action_noise_std": 0}}, r"action_noise_std: .* \(0, 1\]"),
    ({"algo": "td3", "ppo_overrides": {"action_noise_std": "big"}}, r"action_noise_std: .* got 'big'"),
])
def test_bad_algorithm_choices_are_refused_by_name(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        train("nominal", 10, "setpoint", tmp_path / "x", progress_bar=False, **kwargs)
    assert not (tmp_path / "x").exists()


def test_the_train_command_refuses_an_unknown_algo(tmp_path, capsys):
    from agents import cli

    with pytest.raises(SystemExit):
        cli.main(["train", "--task", "nominal", "--algo", "ddpg", "--out", str(tmp_path / "x")])
    assert "--algo: invalid choice: 'ddpg' (choose from 'ppo', 'recurrent-ppo', 'sac', 'td3')" in capsys.readouterr().err
