"""ramp-env: a freeway ramp-metering benchmark on a Godunov LWR motorway.

Importing the package registers ``ramp_env/RampMetering-v0`` (the paper's network, the default
morning peak) and ``ramp_env/RampMeteringLaneDrop-v0`` (the same with S2 at 2 lanes).
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

#: Cycles in the default 06:00-10:00 horizon (40 s cycles).
HORIZON_CYCLES = 360

for _id, _scenario in (("ramp_env/RampMetering-v0", "nominal"), ("ramp_env/RampMeteringLaneDrop-v0", "lane-drop")):
    if _id not in registry:
        register(
            id=_id,
            entry_point="ramp_env.env:RampMeteringEnv",
            vector_entry_point="ramp_env.vector_env:RampMeteringVectorEnv",
            max_episode_steps=HORIZON_CYCLES,
            kwargs={"scenario": _scenario},
        )
