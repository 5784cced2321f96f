"""The faces keep the contracts outside RL code relies on (issue #23, A-G): the KPI info key, seeding,
Gymnasium's vector autoreset modes and attribute access, option errors, SB3's VecEnv indices,
odd action dtypes and shapes, and the numba warm-up. The clients themselves: tests/clients/."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import ramp_env
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.task.config import UnknownOptionError
from ramp_env.task.draws import sub_env_seeds
from ramp_env.envs.vector_env import RampMeteringVectorEnv

ID = "ramp_env/RampMetering-v2"
H = ramp_env.HORIZON_CYCLES


# ---------------------------------------------------------------- (A) KPIs in info["kpis"]
def test_record_episode_statistics_single_env_owns_episode_and_kpis_stay():
    env = gym.wrappers.RecordEpisodeStatistics(gym.make(ID))
    env.reset(seed=0)
    env.action_space.seed(0)
    ret = 0.0
    for _ in range(H):
        _, r, term, trunc, info = env.step(env.action_space.sample())
        ret += r
    assert term and not trunc
    assert info["episode"]["l"] == H and info["episode"]["r"] == pytest.approx(ret)
    assert info["kpis"]["cycles"] == H and ret == pytest.approx(-0.1 * info["kpis"]["tts_vehh"])


def test_record_episode_statistics_vector_wrapper_on_the_native_vector_env():
    venv = gym.wrappers.vector.RecordEpisodeStatistics(gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point"))
    venv.reset(seed=0)
    for _ in range(H):
        _, _, term, _, info = venv.step(np.zeros((2, 3), np.float32))
    assert term.all() and info["_episode"].all() and info["episode"]["l"].tolist() == [H, H]
    assert info["_kpis"].all() and (info["kpis"]["tts_vehh"] > 0).all()
    np.testing.assert_allclose(info["episode"]["r"], -0.1 * info["kpis"]["tts_vehh"], rtol=1e-9)


def test_sb3_vec_monitor_owns_episode_and_the_kpis_stay():
    from stable_baselines3.common.vec_env import VecMonitor

    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (E) no "already wrapped with a Monitor" warning
        venv = VecMonitor(RampMeteringVecEnv(2, step_infos=False))
    venv.seed(0)
    venv.reset()
    for _ in range(H):
        _, _, done, infos = venv.step(np.zeros((2, 3), np.float32))
    assert done.all()
    for info in infos:
        assert info["episode"]["l"] == H and set(info["episode"]) == {"r", "l", "t"}
        assert info["episode"]["r"] == pytest.approx(-0.1 * info["kpis"]["tts_vehh"], rel=1e-5)  # float32 rewards


# ---------------------------------------------------------------- (B) unseeded reset continues the seeded generators
def test_native_vector_env_unseeded_reset_continues_the_seeded_generators():
    n = 3
    runs = []
    for _ in range(2):
        venv = RampMeteringVectorEnv(n)
        venv.reset(seed=7)
        runs.append(venv.reset()[1]["ramp_demand_vehph"])
    np.testing.assert_array_equal(runs[0], runs[1])
    for i, s in enumerate(sub_env_seeds(7, n)):  # as the single env does
        env = RampMeteringEnv()
        env.reset(seed=s)
        np.testing.assert_array_equal(env.reset()[1]["ramp_demand_vehph"], runs[0][i])


# ---------------------------------------------------------------- (C) Gymnasium's VectorEnv contract
def _same_infos(native: dict, sync: dict, path: str = "") -> None:
    """Every entry Gymnasium's SyncVectorEnv reports is the native env's, masks included (the
    native env also reports ``kpis`` at truncations, where the single env under a TimeLimit does not)."""
    for key, v in sync.items():
        if key in ("kpis", "_kpis"):
            continue
        assert key in native, f"{path}{key}"
        if isinstance(v, dict):
            _same_infos(native[key], v, f"{path}{key}.")
        elif key == "final_obs":
            for a, b in zip(native[key], v):
                assert (a is None and b is None) or np.array_equal(a, b), f"{path}{key}"
        else:
            np.testing.assert_array_equal(native[key], v, err_msg=f"{path}{key}")


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_native_vector_env_matches_sync_vector_env_in_every_autoreset_mode(mode):
    n, steps = 2, 3  # episodes cut at 3 steps, so that every mode resets several times
    native = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=steps,
                          autoreset_mode=mode)
    sync = SyncVectorEnv([lambda: gym.make(ID, max_episode_steps=steps)] * n, autoreset_mode=mode)
    assert native.metadata["autoreset_mode"] is mode
    obs_n, info_n = native.reset(seed=3)
    obs_s, info_s = sync.reset(seed=sub_env_seeds(3, n))
    np.testing.assert_array_equal(obs_n, obs_s)
    _same_infos(info_n, info_s)
    ends = 0
    for t, a in enumerate(np.random.default_rng(0).uniform(-1, 1, (10, n, 3)).astype(np.float32)):
        out_n, out_s = native.step(a), sync.step(a)
        for x, y in zip(out_n[:4], out_s[:4]):
            np.testing.assert_array_equal(x, y, err_msg=f"step {t}")
        _same_infos(out_n[4], out_s[4])
        done = out_n[2] | out_n[3]
        ends += int(done.sum())
        if done.any() and mode == AutoresetMode.SAME_STEP:  # the ended step's KPIs moved into final_info
            assert out_n[4]["final_info"]["_kpis"].tolist() == done.tolist() and "kpis" not in out_n[4]
        if done.any() and mode == AutoresetMode.DISABLED:
            with pytest.raises(ResetNeeded, match="reset_mask"):
                native.step(a)
            r_n, r_s = native.reset(options={"reset_mask": done}), sync.reset(options={"reset_mask": done})
            np.testing.assert_array_equal(r_n[0], r_s[0])
            _same_infos(r_n[1], r_s[1])
    assert ends >= 4


def test_native_vector_env_autoreset_mode_errors_and_attributes():
    with pytest.raises(ValueError, match="autoreset_mode: unknown value 'Sometimes'"):
        RampMeteringVectorEnv(2, autoreset_mode="Sometimes")
    venv = RampMeteringVectorEnv(2, autoreset_mode="SameStep", render_mode="ansi")
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert RampMeteringVectorEnv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # the class default untouched
    venv.reset(seed=0)
    assert venv.get_attr("render_mode") == ("ansi", "ansi")
    assert venv.call("max_episode_steps") == (H, H)
    frames = venv.call("render")
    assert len(frames) == 2 and all(isinstance(f, str) for f in frames)
    venv.set_attr("max_episode_steps", 5)
    venv.set_attr("max_episode_steps", [6, 6])
    assert venv.get_attr("max_episode_steps") == (6, 6)
    with pytest.raises(ValueError, match="share one face"):
        venv.set_attr("max_episode_steps", [6, 7])
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([1, 0])})


def test_make_vec_options_reach_the_vector_env():
    venv = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.DISABLED,
                        observation="rich")
    assert venv.metadata["autoreset_mode"] is AutoresetMode.DISABLED and venv.single_observation_space.shape == (34,)
    # Gymnasium 1.4's make_vec refuses vector_kwargs for every vector_entry_point env (its own check,
    # before the env is built): options, autoreset_mode included, are keywords
    with pytest.raises(gym.error.Error, match="vector_kwargs"):
        gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", vector_kwargs={"autoreset_mode": "SameStep"})
    sync = gym.make_vec(ID, num_envs=2, vectorization_mode="sync", vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    assert sync.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP


# ---------------------------------------------------------------- (D) option errors and info scalars
def test_unknown_option_is_a_type_error_and_a_value_error_worded_like_python():
    with pytest.raises(UnknownOptionError) as err:
        gym.make(ID, frameskip=4)
    assert isinstance(err.value, TypeError) and isinstance(err.value, ValueError)
    assert "unexpected keyword argument 'frameskip'" in str(err.value) and "'scenario'" in str(err.value)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'a' \(unknown: \['a', 'b'\]\)"):
        RampMeteringVectorEnv(2, b=1, a=2)


def _leaves(tree: dict):
    for v in tree.values():
        yield from _leaves(v) if isinstance(v, dict) else (v,)


def test_every_info_leaf_has_a_dtype():
    env = gym.make(ID)
    _, info = env.reset(seed=0)
    assert all(hasattr(v, "dtype") for v in _leaves(info))
    for _ in range(H):
        *_, info = env.step(np.zeros(3, np.float32))
    assert all(hasattr(v, "dtype") for v in _leaves(info)) and "kpis" in info


# ---------------------------------------------------------------- (E) SB3 VecEnv indices and wrappers
def test_sb3_vec_env_methods_honour_indices_and_run_once():
    from stable_baselines3.common.monitor import Monitor

    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

    def fresh():
        v = RampMeteringVecEnv(2)
        v.seed(0)
        v.reset()
        return v

    venv, ref = fresh(), fresh()
    out = venv.env_method("reset")  # one reset of the batch, not one per sub-env
    expected = ref.reset()
    assert len(out) == 2 and all(np.array_equal(o, expected) for o in out)
    with pytest.raises(ValueError, match=r"indices \[0\]"):
        venv.env_method("reset", indices=[0])
    with pytest.raises(ValueError, match=r"set_attr\('max_episode_steps'\) with indices \[0\]"):
        venv.set_attr("max_episode_steps", 3, indices=[0])
    assert venv.max_episode_steps == H  # nothing was set
    venv.set_attr("max_episode_steps", 3)
    assert venv.get_attr("max_episode_steps", indices=[1]) == [3]
    with pytest.raises(ValueError, match="out of range"):
        venv.get_attr("max_episode_steps", indices=[2])
    assert venv.env_is_wrapped(Monitor) == [False, False]


# ---------------------------------------------------------------- (F) odd action dtypes and shapes
def test_odd_action_dtypes_are_converted_or_rejected_cleanly():
    acts = np.array([0.5, -0.25, 1.0])
    envs = {dt: RampMeteringEnv() for dt in (np.float32, np.float16, np.longdouble, np.int8, np.uint16, np.bool_)}
    for env in envs.values():
        env.reset(seed=1)
    ref = envs.pop(np.float32).step(acts.astype(np.float32))
    for dt, env in envs.items():
        out = env.step(acts.astype(dt))
        if dt in (np.float16, np.longdouble):  # these values are exact in every float dtype
            np.testing.assert_array_equal(out[0], ref[0])
            assert out[1] == ref[1]
    env = RampMeteringEnv()
    env.reset(seed=1)
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step(np.array([np.longdouble("1e400"), 0.0, 0.0]))  # beyond float64's range (x86 extended precision)
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step(np.array([np.nan, 0.0, 0.0], dtype=np.float16))
    with pytest.raises(ValueError, match="numeric"):
        env.step(np.array(["a", "b", "c"]))


def test_a_batched_action_on_the_single_env_raises_and_changes_nothing():
    env, ref = RampMeteringEnv(), RampMeteringEnv()
    env.reset(seed=2)
    ref.reset(seed=2)
    with pytest.raises(ValueError, match=r"action has shape \(1, 3\); expected \(3,\)"):
        env.step(np.zeros((1, 3), np.float32))
    np.testing.assert_array_equal(env.step(np.zeros(3, np.float32))[0], ref.step(np.zeros(3, np.float32))[0])
    venv = RampMeteringVectorEnv(1)  # a vector env of one takes (1, 3) only
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected \(1, 3\)"):
        venv.step(np.zeros(3, np.float32))


# ---------------------------------------------------------------- (G) threads and compilation
def test_warmup_command_fills_the_numba_cache(tmp_path, capsys):
    from agents.cli import main

    assert main(["warmup"]) == 0
    assert "numba kernels compiled or loaded from the cache in" in capsys.readouterr().out


def test_an_explicit_omp_wait_policy_wins_over_the_import_default():
    code = "import os, ramp_env; print(os.environ['OMP_WAIT_POLICY'])"
    for env, expected in (({"OMP_WAIT_POLICY": "active"}, "active"), ({}, "passive")):
        base = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
        out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, capture_output=True, text=True, check=True)
        assert out.stdout.strip() == expected
