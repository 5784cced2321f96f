"""torchrl's GymEnv (by id) and GymWrapper (over the native vector env), as they come."""

from __future__ import annotations

import pytest
import torch
from gymnasium.vector import AutoresetMode
from torchrl.envs import GymEnv, GymWrapper
from torchrl.envs.gym_like import default_info_dict_reader
from torchrl.envs.utils import check_env_specs

import ramp_env
from ramp_env.envs.vector_env import RampMeteringVectorEnv

ID = "ramp_env/RampMetering-v2"


def test_gym_env_by_id_runs_across_an_episode_end_and_reads_infos():
    env = GymEnv(ID)  # probes frameskip: needs the "unexpected keyword argument" TypeError
    check_env_specs(env)
    env.set_info_dict_reader(default_info_dict_reader(["tts", "vehicles", "queue_veh"]))  # NumPy scalars and arrays
    env.set_seed(0)
    td = env.rollout(ramp_env.HORIZON_CYCLES + 40, break_when_any_done=False)
    assert td.shape == (400,) and int(td["next", "terminated"].sum()) == 1
    assert td["next", "queue_veh"].shape == (400, 3) and td["next", "tts"].dtype == torch.float64
    assert bool((td["next", "tts"] > 0).all())


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_gym_wrapper_over_the_native_vector_env(mode):
    env = GymWrapper(RampMeteringVectorEnv(2, autoreset_mode=mode, max_episode_steps=50))
    check_env_specs(env)
    td = env.rollout(120, break_when_any_done=False)
    assert td.shape == (2, 120) and int(td["next", "truncated"].sum()) == 4  # 2 cuts each, at steps 50 and 100


def test_gym_wrapper_refuses_next_step_autoreset_with_torchrls_own_message():
    with pytest.raises(RuntimeError, match="SAME_STEP or DISABLED"):
        GymWrapper(RampMeteringVectorEnv(2))
