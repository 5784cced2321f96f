"""PettingZoo's API and seed tests on the parallel face and its AEC conversion, as they come."""

from __future__ import annotations

import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test
from pettingzoo.utils.conversions import parallel_to_aec

from ramp_env.envs.parallel_env import RampMeteringParallelEnv

pytestmark = [
    pytest.mark.filterwarnings("ignore:.*ignoring unknown option"),  # the API test passes arbitrary options
    pytest.mark.filterwarnings("ignore:We recommend agents to be named"),  # agents are the ramps' names (R1, ...)
]


def test_parallel_api_and_seed_tests():
    parallel_api_test(RampMeteringParallelEnv(), num_cycles=400)
    parallel_seed_test(RampMeteringParallelEnv, num_cycles=400)


def test_aec_api_and_seed_tests():
    api_test(parallel_to_aec(RampMeteringParallelEnv(action="discrete")), num_cycles=400)
    seed_test(lambda: parallel_to_aec(RampMeteringParallelEnv()), num_cycles=400)


def test_aec_last_step_reports_the_kpis():
    env = parallel_to_aec(RampMeteringParallelEnv())
    env.reset(seed=0)
    for agent in env.agent_iter():
        *_, term, trunc, info = env.last()
        env.step(None if term or trunc else env.action_space(agent).sample())
        if term:
            assert info["kpis"]["cycles"] == 360
            break
    else:
        pytest.fail("the episode did not end")
