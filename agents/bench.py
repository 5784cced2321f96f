"""Throughput measurements (the ``benchmarks/`` scripts and ``ramp-env bench`` use these) and the
numba warm-up (``ramp-env warmup``)."""

from __future__ import annotations

import time

import gymnasium as gym
import numba
import numpy as np
from numba import njit

import ramp_env  # noqa: F401  (registers the ids)
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import paper_network
from ramp_env.road.scenarios import load_scenario
from ramp_env.units import SECONDS_PER_HOUR

ID = "ramp_env/RampMetering-v2"


@njit(cache=True, error_model="numpy")
def godunov_sweep(rho, table, x_fac, len_fac, acc, n_sub):  # pragma: no cover - compiled by numba
    """The bare sweep of :mod:`benchmarks.bench_layout` (scenario-outer layout): ``n_sub`` internal steps of the
    Godunov interface loop on ``rho`` (scenarios, cells) veh/km, no ramps or bookkeeping."""
    n, nc = rho.shape
    x_max = table.shape[0] - 1e-9
    for s in range(n):
        for _ in range(n_sub):
            dem_prev = 0.0
            in_prev = 0.0
            for i in range(nc + 1):
                if i < nc:
                    rc = rho[s, i]
                    acc[s, i] += rc
                    x = min(rc * x_fac[i], x_max)
                    j = int(x)
                    f = x - j
                    dem_i = 3.0 * (table[j, 0] + f * table[j, 1])
                    sup = 3.0 * (table[j, 2] + f * table[j, 3])
                else:
                    dem_i = 0.0
                    sup = 1e30
                fm = min(5000.0 if i == 0 else dem_prev, sup)
                if i > 0:
                    rho[s, i - 1] += len_fac[i - 1] * (in_prev - fm)
                in_prev = fm
                dem_prev = dem_i


def best_thread_s(call, prepare, repeats: int) -> float:
    """The fewest thread CPU seconds (a shared machine's other loads count less) of ``call()`` over ``repeats``
    runs, each after ``prepare()`` (untimed); one more run before them compiles / warms up."""
    best = np.inf
    for k in range(repeats + 1):
        prepare()
        t0 = time.thread_time()
        call()
        if k:
            best = min(best, time.thread_time() - t0)
    return best


def synthetic_sweep_case(n: int, n_cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The bare sweep's synthetic road, the same for every run: ``table`` (1001 grid intervals x [D_i, D_(i+1) - D_i,
    S_i, S_(i+1) - S_i], veh/h/lane: the running maxima of a triangular diagram, 2000 veh/h/lane at grid point 200,
    0 at 0 and at 1001), densities ``rho0`` (``n`` x ``n_cells``, veh/km, uniform in 10-200), ``x_fac`` (5 grid points
    per veh/km), ``len_fac`` (h/km: 8 s steps over 0.5 km cells). At the sweep's 3 lanes the free speed is 150 km/h, 0.33 km
    a step (CFL 0.67), so densities stay in [0, 200.2] veh/km and every lookup inside the table however many steps run
    (a table that is no flux empties cells below zero and reads outside itself)."""
    grid = np.arange(1002.0)
    q = 2000.0 * np.minimum(grid / 200.0, (1001.0 - grid) / 801.0)
    dem, sup = np.maximum.accumulate(q), np.maximum.accumulate(q[::-1])[::-1]
    table = np.ascontiguousarray(np.stack([dem[:-1], np.diff(dem), sup[:-1], np.diff(sup)], axis=-1))
    rho0 = np.random.default_rng(0).uniform(10.0, 200.0, (n, n_cells))
    return table, rho0, np.full(n_cells, 5.0), np.full(n_cells, 8.0 / SECONDS_PER_HOUR / 0.5)


def sweep_bound_cycles_per_s(n: int, n_cells: int, n_sub: int, repeats: int = 15) -> float:
    """Scenario-cycles per second of :func:`godunov_sweep` on one thread (best of ``repeats``), ``n``
    scenarios of ``n_cells`` cells: an upper bound for a kernel doing at least this sweep
    (``benchmarks/bench_layout.py`` prints it as ``bound_scenario_cycles_per_s_per_thread``)."""
    table, rho0, x_fac, len_fac = synthetic_sweep_case(n, n_cells)
    acc = np.zeros((n, n_cells))
    rho = rho0.copy()
    return n / best_thread_s(lambda: godunov_sweep(rho, table, x_fac, len_fac, acc, n_sub),
                              lambda: np.copyto(rho, rho0), repeats)


def nominal_at_cycle_120(n: int) -> Simulator:
    """``n`` nominal days (seeds 0 .. n-1, random greens of 15-29 s) simulated to cycle 120 (the morning peak)."""
    sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(), n=n)
    sim.reset([np.random.default_rng(i) for i in range(n)])
    rng = np.random.default_rng(1)
    for _ in range(120):
        sim.step(rng.uniform(15.0, 29.0, (n, 3)))
    return sim


def plant_table_sweep_cycles_per_s(n: int, repeats: int = 15) -> float:
    """Scenario-cycles per second of :func:`godunov_sweep` on one thread at the plant's own operating points: the
    densities (veh/km) of ``n`` nominal days at cycle 120, the first segment's demand/supply table (2000 intervals of
    0.05 % occupancy, 64 kB, where the bound's is 1001 synthetic rows, 32 kB), each cell's density-to-grid factor for
    its lanes: whether the bound's synthetic numbers flatter it."""
    sim = nominal_at_cycle_120(n)
    st, consts = sim.plant.static(), sim.kernel_args.items.consts
    lanes = sim.lanes_schedules[0, 120]
    x_fac = consts.occ_per_rho / lanes * consts.inv_grid_step
    len_fac = consts.cycle_s / consts.n_sub / SECONDS_PER_HOUR / st.length
    table = np.ascontiguousarray(st.table[0])
    rho0, rho, acc = sim.rho.copy(), sim.rho.copy(), np.zeros_like(sim.rho)
    return n / best_thread_s(lambda: godunov_sweep(rho, table, x_fac, len_fac, acc, consts.n_sub),
                              lambda: np.copyto(rho, rho0), repeats)


def simulator_cycles_per_s(n: int, seconds: float) -> float:
    """Scenario-cycles per second of the bare simulator, ``n`` scenarios per batch, resets included."""
    sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(), n=n)
    rngs = [np.random.default_rng(i) for i in range(n)]
    green = np.full((n, 3), 20.0)
    sim.reset(rngs)
    sim.step(green)  # compile / warm up
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        if sim.done[0]:
            sim.reset(rngs)
        sim.step(green)
        steps += 1
    return steps * n / (time.perf_counter() - t0)


def single_stepper(env_id: str):
    """A function ``burst(seconds) -> steps/s`` stepping ``gym.make(env_id)`` with random actions
    (resets included), continuing the same env from burst to burst."""
    env = gym.make(env_id)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(256)]

    def burst(seconds: float) -> float:
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            _, _, term, trunc, _ = env.step(actions[steps % 256])
            steps += 1
            if term or trunc:
                env.reset()
        return steps / (time.perf_counter() - t0)
    return burst


def single_vs_reference(env_id: str, reference_id: str, seconds: float, rounds: int = 15) -> tuple[float, float, float]:
    """(steps/s of ``env_id``, of ``reference_id``, median ratio), both via ``gym.make``, measured in
    alternating bursts of ``seconds / rounds`` each (medians: a shared machine's speed drifts)."""
    ours, ref = single_stepper(env_id), single_stepper(reference_id)
    ours(0.1), ref(0.1)  # warm up
    a, b = [], []
    for _ in range(rounds):
        b.append(ref(seconds / rounds))
        a.append(ours(seconds / rounds))
    return float(np.median(a)), float(np.median(b)), float(np.median(np.divide(a, b)))


def vector_steps_per_s(make, n: int, seconds: float, clock=time.perf_counter) -> float:
    """Env-steps per second of the vector env ``make(n)`` with random actions (autoresets included), over
    ``seconds`` of ``clock`` (``time.thread_time``: the calling thread's CPU time, for a one-thread run)."""
    venv = make(n)
    venv.reset(seed=0)
    actions = [venv.action_space.sample() for _ in range(16)]
    venv.step(actions[0])
    steps, t0 = 0, clock()
    while clock() - t0 < seconds:
        venv.step(actions[steps % 16])
        steps += 1
    venv.close()
    return steps * n / (clock() - t0)


def ppo_timesteps_per_s(make_venv, n_envs: int, total: int, **ppo_kwargs) -> float:
    """PPO (MlpPolicy, CPU) training timesteps per second on ``make_venv(n_envs)``."""
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", make_venv(n_envs), seed=0, device="cpu", verbose=0, **ppo_kwargs)
    model.learn(total_timesteps=model.n_steps * n_envs)  # warm-up: compile, allocate
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, reset_num_timesteps=True)
    return total / (time.perf_counter() - t0)


def reset_ms(n: int, repeats: int = 5) -> float:
    """Milliseconds to reset ``n`` scenarios with fresh demand days (median of ``repeats``)."""
    sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(), n=n)
    times = []
    for k in range(repeats + 1):
        rngs = [np.random.default_rng([k, i]) for i in range(n)]
        t0 = time.perf_counter()
        sim.reset(rngs)
        times.append(time.perf_counter() - t0)
    return float(np.median(times[1:]) * 1e3)  # the first one warms up


def simulator_report(seconds: float) -> dict:
    out = {f"batch_{n}_scenario_cycles_per_s": round(simulator_cycles_per_s(n, seconds)) for n in (1, 64, 256, 1024)}
    out.update({f"reset_{n}_ms": round(reset_ms(n), 3) for n in (1, 1024)})
    out["targets"] = {"batch_1024_scenario_cycles_per_s": 2_500_000}
    return out


def oracle_report(days: int = 4, scenario: str = "nominal") -> dict:
    """Wall seconds per day of the oracle at its default budget, ``days`` test days in one batch
    (warm starts included), and its mean gain over no metering on them."""
    from agents.actors import OracleActor
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    seeds = list(range(days))
    venv = RampMeteringVectorEnv(days, scenario=scenario)
    venv.reset(seed=seeds)
    t0 = time.perf_counter()
    actor = OracleActor(venv, seeds)
    wall = time.perf_counter() - t0
    res = actor.result
    nm = res.warm_objective["no-metering"]
    return {"days": days, "seconds_per_day": round(wall / days, 2), "planning_seconds_per_day": round(res.wall_s / days, 2),
            "evaluations_per_day": res.evaluations, "mean_gain_pct": round(float(100 * np.mean((nm - res.objective) / nm)), 2),
            "target_seconds_per_day": 8.0}


#: What one unit of each rate of :func:`one_thread_vs_bound` is (the JSON states it beside the ratios).
WORK_PER_STEP = {
    "native_env_step": "one env step of RampMetering-v2 (nominal, ctm, paper network: 26 cells, 3 on-ramps): one "
                       "40 s signal cycle = 5 internal steps of the Godunov loop over 27 interfaces with the ramp merges, "
                       "queues, breakdown state, detectors and KPI sums (the kernel), then observation, reward, info and "
                       "autoreset (Python); random actions; mean over the measuring time",
    "kernel_scenario_cycle": "the kernel's part of that step alone (ctm_block over 1024 scenarios, the state of cycle 120 "
                             "restored before each call, thread CPU time)",
    "bare_sweep_scenario_cycle": "the same 5 internal steps over the same 26 cells and 27 interfaces of the bare sweep "
                                 "(agents.bench.godunov_sweep): density -> demand/supply interpolated in one 1001-interval "
                                 "triangular table (synthetic_sweep_case) -> min -> density update, one accumulator; no ramps, queues, breakdowns, "
                                 "detectors, books or env; its 1024 x 26 state stays in L2 from repeat to repeat (best of "
                                 "15), where the kernel reads and writes ~3 kB per scenario-cycle (which does not slow "
                                 "it: bench_layout.py --plant)",
}


def kernel_cycles_per_s(n: int, repeats: int = 20) -> float:
    """Scenario-cycles per second of the CTM kernel alone on the calling thread: ``ctm_block`` over ``n``
    nominal days at cycle 120 (the state restored before each call, outside the timing; thread CPU time,
    best of ``repeats``, so that a shared machine's other loads count less)."""
    sim = nominal_at_cycle_120(n)
    arrays = sim.row_arrays()
    saved = {name: a.copy() for name, a in arrays.items()}
    block = sim.plant.kernels[0]

    def restore() -> None:
        for name, a in arrays.items():
            a[...] = saved[name]
    return n / best_thread_s(lambda: block(sim.kernel_args, 0, n), restore, repeats)


def one_thread_vs_bound(seconds: float, rounds: int = 3) -> dict:
    """The native vector env at N = 1024 and the CTM kernel alone, both on one numba thread, against the bare
    sweep's one-thread bound (:data:`WORK_PER_STEP`), in ``rounds`` interleaved rounds (bound, env, kernel),
    all three in the thread's CPU time: the median rates and the median of each round's ratios."""
    n_cells, n_sub = paper_network().n_cells, SimConfig().substeps
    native = lambda n: gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point")  # noqa: E731
    threads = numba.get_num_threads()
    numba.set_num_threads(1)  # the bound is one thread's: so are the rates set beside it
    try:
        rows = [(sweep_bound_cycles_per_s(1024, n_cells, n_sub), vector_steps_per_s(native, 1024, seconds, time.thread_time),
                 kernel_cycles_per_s(1024)) for _ in range(rounds)]
    finally:
        numba.set_num_threads(threads)
    bound, env, kernel = (np.array(col) for col in zip(*rows))
    return {"bare_sweep_bound_N1024_per_thread": round(float(np.median(bound))),
            "native_N1024_one_thread_env_steps_per_s": round(float(np.median(env))),
            "native_N1024_one_thread_ratio_to_bare_sweep": round(float(np.median(env / bound)), 3),
            "kernel_N1024_one_thread_scenario_cycles_per_s": round(float(np.median(kernel))),
            "kernel_N1024_one_thread_ratio_to_bare_sweep": round(float(np.median(kernel / bound)), 3),
            "rounds": rounds, "work_per_step": WORK_PER_STEP}


def env_report(seconds: float, ppo_steps: int = 0) -> dict:
    """Single env vs CartPole, vector envs, and (``ppo_steps`` > 0) PPO training throughput."""
    # the one-thread comparison first: measured after the parallel runs the bound came out at about half
    # (1.6 M vs 2.9 M on 2 vCPUs); its rounds interleave the bound and the rates set beside it
    one = one_thread_vs_bound(seconds)
    ours, cart, ratio = single_vs_reference(ID, "CartPole-v1", 2 * seconds)
    out: dict = {"single": {"cartpole_steps_per_s": round(cart), "ramp_env_steps_per_s": round(ours),
                            "ratio_to_cartpole": round(ratio, 3), "target_ratio": 0.3}}
    native = lambda n: gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point")  # noqa: E731
    vec = {f"native_N{n}_env_steps_per_s": round(vector_steps_per_s(native, n, seconds)) for n in (1, 64, 1024)}
    vec["cartpole_native_N1024_env_steps_per_s"] = round(vector_steps_per_s(
        lambda n: gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"), 1024, seconds))
    vec["sync_vector_env_N64_env_steps_per_s"] = round(vector_steps_per_s(
        lambda n: gym.make_vec(ID, num_envs=n, vectorization_mode="sync"), 64, seconds))
    vec["target_native_N1024"] = 2_000_000
    vec["numba_threads"] = numba.get_num_threads()
    vec.update(one)
    vec["target_ratio_to_bare_sweep"] = 0.5
    out["vector"] = vec
    if ppo_steps > 0:
        from stable_baselines3.common.env_util import make_vec_env

        from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

        dummy = lambda n: make_vec_env(ID, n_envs=n, seed=0)  # noqa: E731
        batched = lambda n: RampMeteringVecEnv(n, step_infos=False)  # noqa: E731
        large = {"n_steps": 64, "batch_size": 4096, "n_epochs": 4}
        out["ppo_timesteps_per_s"] = {
            "default_8envs_ramp_vecenv": round(ppo_timesteps_per_s(batched, 8, ppo_steps)),
            "default_8envs_dummyvecenv": round(ppo_timesteps_per_s(dummy, 8, ppo_steps)),
            "large_batch_256envs_ramp_vecenv": round(ppo_timesteps_per_s(batched, 256, 4 * ppo_steps, **large)),
            "large_batch_256envs_dummyvecenv": round(ppo_timesteps_per_s(dummy, 256, 4 * ppo_steps, **large)),
        }
    return out


def warm_up() -> float:
    """Compile every numba kernel of the env faces into numba's on-disk cache (the first run after
    an install compiles for several seconds; later processes load the cache); returns the seconds taken."""
    from ramp_env.task.actions import ACTION_TYPES
    from ramp_env.plants.simulator import PARALLEL_MIN_BATCH
    from ramp_env.envs.env import RampMeteringEnv
    from ramp_env.plants import PLANTS
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    t0 = time.perf_counter()
    for plant in PLANTS:
        for n in (1, PARALLEL_MIN_BATCH):  # the serial and the threaded kernel
            venv = RampMeteringVectorEnv(n, plant=plant, observation="rich")
            venv.reset(seed=0)
            venv.step(np.zeros((n, venv.task.n_ramps), np.float32))
    for kind in ACTION_TYPES:
        env = RampMeteringEnv(action=kind)
        env.reset(seed=0)
        for dtype in (np.float32, np.float64, np.int64):  # the action dtypes compiled for
            env.step(np.zeros(env.task.n_ramps, dtype))
    return time.perf_counter() - t0
