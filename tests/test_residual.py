"""Residual agents (agents.residual): with no correction they are their base controller bit for bit,
on the harness and on the training face; bad actions and specs raise and change nothing; a tiny
training run writes a model the harness runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.evaluation import run_task
from agents.registry import resolve_policy
from agents.residual import ResidualActor, ResidualCore, ResidualSpec
from agents.residual_vec_env import ResidualVecEnv
from agents.rollout import Policy
from agents.training import train
from baselines import ControllerContext
from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
from ramp_env.suite import get_task

DAYS = [100, 101]


class Constant:
    """A stand-in for a trained model: the same correction at every ramp."""

    def __init__(self, value: float):
        self.value = value

    def predict(self, obs, deterministic=True, **_):
        return np.full((obs.shape[0], 3), self.value, np.float32), None


def _policy(value: float, spec: ResidualSpec = ResidualSpec()) -> Policy:
    return Policy("constant", {"action": "seconds", "history_cycles": 2},
                  lambda venv, seeds: ResidualActor(Constant(value), lambda o: o, venv, spec))


def _sb3_env(task: str, n: int = len(DAYS)) -> RampMeteringVecEnv:
    options = get_task(task).env_options(action="seconds")
    venv = RampMeteringVecEnv(n, step_infos=False, demand_seeds=DAYS, **options)
    venv.seed(0)
    return venv


@pytest.mark.parametrize("task", ["nominal", "sensor-faults"])
def test_no_correction_is_the_base_controller_bit_for_bit(task):
    zero = [r["tts"] for r in run_task(_policy(0.0), task, DAYS)[0]]
    base = [r["tts"] for r in run_task("hero-tuned", task, DAYS, env_overrides={"action": "seconds"})[0]]
    assert zero == base


def test_the_training_face_with_no_correction_is_the_base_controller_too():
    env = ResidualVecEnv(_sb3_env("nominal"))
    obs = env.reset()
    assert obs.shape == (2, env.observation_space.shape[0]) and env.observation_space.contains(obs[0])
    while True:
        obs, _, dones, infos = env.step(np.zeros((2, 3), np.float32))
        if dones.any():
            break
    base = [r["tts"] for r in run_task("hero-tuned", "nominal", DAYS, env_overrides={"action": "seconds"})[0]]
    assert [float(i["kpis"]["tts_vehh"]) for i in infos] == base
    assert infos[0]["terminal_observation"].shape == obs[0].shape


def test_a_correction_moves_the_greens_within_the_signal_bounds():
    venv = _sb3_env("nominal")
    core = ResidualCore(ResidualSpec(max_correction_s=7.0), ControllerContext.from_env(venv), 2)
    venv.reset()
    core.propose(venv.task.info_arrays(), np.ones(2, bool))
    up, down = core.actions(np.ones((2, 3))), core.actions(-np.ones((2, 3)))
    assert np.all(up >= down) and np.all(up - down <= 14.0 + 1e-5)
    assert np.all((down >= core.ctx.green_min_s) & (up <= core.ctx.green_max_s))
    more = [r["tts"] for r in run_task(_policy(1.0), "nominal", DAYS)[0]]  # always more green: toward dark signals
    dark = [r["tts"] for r in run_task("no-metering", "nominal", DAYS)[0]]
    base = [r["tts"] for r in run_task(_policy(0.0), "nominal", DAYS)[0]]
    assert more != base and np.allclose(more, dark, rtol=0.05)


@pytest.mark.parametrize("bad, match", [(np.full((2, 3), np.nan), "NaN"), (np.zeros((2, 2)), "shape")])
def test_a_bad_action_raises_and_changes_nothing(bad, match):
    env = ResidualVecEnv(_sb3_env("nominal"))
    env.reset()
    before, steps = env.core.base_s.copy(), env.venv.task.cycle_index.copy()
    with pytest.raises(ValueError, match=match):
        env.step_async(bad)
    assert np.array_equal(env.core.base_s, before) and np.array_equal(env.venv.task.cycle_index, steps)


def test_bad_specs_and_envs_are_refused_by_name():
    with pytest.raises(ValueError, match="unknown controller 'herotuned'.*'hero-tuned'"):
        ResidualSpec(base="herotuned")
    with pytest.raises(ValueError, match=r"max_correction_s must be in \(0, 14\]"):
        ResidualSpec(max_correction_s=20.0)
    with pytest.raises(ValueError, match="action='seconds'"):
        ResidualVecEnv(RampMeteringVecEnv(1, action="normalized"))
    with pytest.raises(ValueError, match="vsl"):
        ResidualVecEnv(RampMeteringVecEnv(1, **get_task("nominal-vsl").env_options(action="seconds")))


def test_tiny_residual_training_writes_a_model_that_the_harness_runs(tmp_path):
    spec = ResidualSpec("alinea-tuned", 5.0)
    out = train("nominal", 500, "fast", tmp_path / "res", eval_episodes=1, eval_every_steps=10_000, progress_bar=False,
                ppo_overrides={"n_steps": 8, "batch_size": 128, "n_epochs": 1}, residual=spec)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["residual"] == {"base": "alinea-tuned", "max_correction_s": 5.0} and meta["env_options"]["action"] == "seconds"
    policy = resolve_policy(str(out), "nominal", task="nominal")
    assert policy.env_options["action"] == "seconds"
    records, _ = run_task(policy, "nominal", [0, 1])
    again, _ = run_task(str(out), "nominal", [0, 1])
    assert [r["tts"] for r in records] == [r["tts"] for r in again] and records[0]["tts"] > 0


def test_the_actor_warmup_trains_the_critic_only(tmp_path):
    from stable_baselines3 import PPO

    kwargs = {"n_steps": 8, "batch_size": 128, "n_epochs": 2}
    out = train("nominal", 1024, "fast", tmp_path / "warm", eval_episodes=1, eval_every_steps=10_000, progress_bar=False,
                ppo_overrides=kwargs, residual=ResidualSpec(), actor_warmup_steps=10_000)
    trained = PPO.load(out / "last_model.zip", device="cpu").policy.state_dict()
    fresh = PPO("MlpPolicy", ResidualVecEnv(_sb3_env("nominal", 64)), seed=0, device="cpu", **kwargs).policy.state_dict()
    actor = [k for k in fresh if k.startswith(("mlp_extractor.policy_net", "action_net", "log_std"))]
    critic = [k for k in fresh if k.startswith(("mlp_extractor.value_net", "value_net"))]
    assert actor and critic and json.loads((out / "meta.json").read_text())["actor_warmup_steps"] == 10_000
    assert all(np.array_equal(trained[k].numpy(), fresh[k].numpy()) for k in actor)
    assert not all(np.array_equal(trained[k].numpy(), fresh[k].numpy()) for k in critic)


@pytest.mark.parametrize("argv, message", [
    (["--ppo", "{learning_rate: 1}"], "--ppo: not JSON"),
    (["--ppo", "[1]"], "--ppo: a JSON object"),
    (["--residual", "hero-tuned", "--action", "setpoint"], "--residual and --action"),
    (["--residual", "heroo"], "unknown controller 'heroo'"),
])
def test_the_train_command_refuses_bad_options_by_name(tmp_path, capsys, argv, message):
    from agents import cli

    assert cli.main(["train", "--task", "nominal", "--timesteps", "10", "--out", str(tmp_path / "x"), *argv]) != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_the_offsets_script_measures_the_base_against_itself_and_a_constant_correction():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "residual_offsets.py"
    out = subprocess.run([sys.executable, str(script), "--days", "100-101", "--offsets", "1"], capture_output=True,
                         text=True, check=True).stdout
    rows = {r["correction_s"]: r for r in json.loads(out)["offsets"]}
    assert set(rows) == {0.0, 1.0} and rows[0.0]["change_pct"] == 0.0
    base = [r["tts"] for r in run_task("hero-tuned", "nominal", [100, 101], env_overrides={"action": "seconds"})[0]]
    assert rows[0.0]["tts_vehh"] == round(float(np.mean(base)), 1) and rows[1.0]["tts_vehh"] != rows[0.0]["tts_vehh"]


@pytest.mark.slow
def test_the_documented_constant_corrections_are_the_scripts():
    """docs/agents.md's figures of a constant correction to hero-tuned on nominal, rerun (validation days 100-119)."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(root / "scripts" / "residual_offsets.py")], capture_output=True, text=True,
                         check=True).stdout
    rows = {r["correction_s"]: r for r in json.loads(out)["offsets"]}
    text = (root / "docs" / "agents.md").read_text()
    quoted = re.search(r"<!-- offsets -->(.*?)<!-- /offsets -->", text, re.S).group(1)
    expected = ", ".join(f"{rows[c]['change_pct']:+.1f} % at {'+' if c > 0 else '−'}{abs(c):g} s ({rows[c]['tts_vehh']:.1f} veh·h)"
                         for c in (0.5, -0.5, 1.0, -1.0))
    assert quoted == expected
    assert f"against {rows[0.0]['tts_vehh']:.1f} veh·h without it" in text
