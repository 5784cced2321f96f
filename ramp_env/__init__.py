"""ramp-env: a freeway ramp-metering benchmark on a Godunov LWR motorway.

Importing the package registers one Gymnasium id per task of the benchmark suite
(:data:`ramp_env.suite.TASKS`): ``ramp_env/RampMetering-v2`` (the paper's network, the default
morning peak), ``ramp_env/RampMeteringLaneDrop-v2`` (the same day with an incident: S2 at 2 lanes
from 07:30 to 08:30), and the others. Version history: :class:`ramp_env.envs.env.RampMeteringEnv`.
"""

import os

# The batched kernel forks two or more OpenMP threads for each cycle of tens of microseconds. With
# GNU OpenMP's default spin-waiting, a machine whose other cores are busy (a second job, Ray
# workers) makes every join wait for a descheduled spinner: the oracle ran 50x slower beside one
# busy process. Passive waiting costs about a fifth of the batched speed on an idle machine and
# keeps it near the serial speed on a busy one. Only a default: an explicit setting wins. It is
# process-wide (an OpenMP runtime loaded later, torch's, reads it too): set OMP_WAIT_POLICY before
# importing ramp_env to opt out (docs/env_api.md, "First run and threads").
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

from gymnasium.envs.registration import register, registry  # noqa: E402

__version__ = "0.3.0"

#: Cycles in the default 06:00-10:00 horizon (40 s cycles).
HORIZON_CYCLES = 360

from ramp_env.suite import TASKS  # noqa: E402

# One id per suite task. No max_episode_steps: every face ends its episodes itself at its scenario's
# horizon (360 cycles for the registered scenarios, whatever a custom scenario has), so no TimeLimit
# cuts a longer one.
for _task in TASKS.values():
    if _task.env_id not in registry:
        register(
            id=_task.env_id,
            entry_point="ramp_env.envs.env:RampMeteringEnv",
            vector_entry_point="ramp_env.envs.vector_env:RampMeteringVectorEnv",
            kwargs=dict(_task.options),
        )
