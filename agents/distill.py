"""``distilled-plan``: the demand-knowing stochastic plan distilled into a causal policy (issue 36's
privileged-teacher route).

The teacher is the score's own "1": the open-loop plan searched for a day's demand over sampled
luck (:func:`agents.protocol.stochastic_plan.plan_days`), computed on **training days** only. The student
sees what any causal controller sees (the env's rich observation, the task's readings such as the
rain forecast included) plus exponential averages of it (its memory of the day so far), and is
fitted to the teacher's greens (s) by regression, DAgger-style: first on the teacher's own runs,
then on the states the student itself reaches, labelled with the teacher's green for that day and
cycle. The teacher's labels never reach the student at run time: it acts on observations only.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from agents.rollout import Policy
from baselines import ControllerContext, Measurements, make_controller
from agents.protocol.stochastic_plan import cases, plan_days
from agents.seeds import TRAIN, format_seeds
from ramp_env.suite import SuiteTask, get_task
from ramp_env.envs.vector_env import RampMeteringVectorEnv

#: The student's env options: the rich observation, and greens in seconds as its action.
ENV_OPTIONS = {"observation": "rich", "action": "seconds"}
#: The draws of the student's training runs (never a test draw; the plan's own are 1000-1007).
TRAIN_DRAWS = tuple(range(2000, 2008))


@dataclass(frozen=True)
class DistillParams:
    """The student's memory (time constants of its exponential averages, cycles), its network
    (hidden layers' widths), the fit (epochs per round, batch, learning rate, L2 weight decay),
    the DAgger rounds after the teacher's own runs, the seed of its initial weights, and the
    classical controller it corrects (``base``: its greens, computed causally from the same
    measurements, are an input and the output's offset), if any."""

    ema_cycles: tuple[int, ...] = (8, 45)
    hidden: tuple[int, ...] = (128, 128)
    epochs: int = 20
    batch: int = 4096
    lr: float = 1e-3
    weight_decay: float = 1e-5
    dagger_rounds: int = 2
    seed: int = 0
    #: A classical controller the student corrects (its greens a feature and the output's offset), or None.
    base: str | None = None


class Features:
    """The student's causal input: the observation and its exponential averages over
    ``ema_cycles`` (reset at the start of each episode)."""

    def __init__(self, ema_cycles: Sequence[int]):
        self.alphas = np.array([1.0 / max(1, c) for c in ema_cycles])
        self.ema: np.ndarray | None = None

    def reset(self) -> None:
        self.ema = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if self.ema is None:
            self.ema = np.repeat(obs[None], len(self.alphas), axis=0)
        else:
            a = self.alphas[:, None, None]
            self.ema = (1 - a) * self.ema + a * obs[None]
        return np.concatenate([obs, *self.ema], axis=1).astype(np.float32)


def _net(n_in: int, n_out: int, hidden: Sequence[int]):
    import torch

    layers, width = [], n_in
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.Tanh()]
        width = h
    layers.append(torch.nn.Linear(width, n_out))
    return torch.nn.Sequential(*layers)


class Student:
    """The fitted network: features -> greens (s) in [green_min_s, green_max_s] (a sigmoid squashes)."""

    def __init__(self, n_in: int, n_ramps: int, green_min_s: float, green_max_s: float, params: DistillParams):
        import torch

        torch.manual_seed(params.seed)
        self.params, self.lo, self.hi = params, float(green_min_s), float(green_max_s)
        self.net = _net(n_in, n_ramps, params.hidden)
        self.mean = np.zeros(n_in, np.float32)
        self.std = np.ones(n_in, np.float32)

    def _torch_greens(self, x, base):
        import torch

        if base is None:
            return self.lo + (self.hi - self.lo) * torch.sigmoid(self.net(x))
        return base + (self.hi - self.lo) * torch.tanh(self.net(x))

    def greens(self, features: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        """Greens (s) for ``features`` (and the base controller's greens (s), where it has one)."""
        import torch

        with torch.no_grad():
            x = torch.as_tensor((features - self.mean) / self.std)
            b = None if base is None else torch.as_tensor(base, dtype=torch.float32)
            return np.clip(self._torch_greens(x, b).numpy().astype(np.float64), self.lo, self.hi)

    def fit(self, x: np.ndarray, y: np.ndarray, base: np.ndarray | None, rng: np.random.Generator) -> float:
        """Least squares on greens (s) over ``params.epochs`` epochs; returns the last epoch's RMSE (s)."""
        import torch

        self.mean = x.mean(0)
        self.std = np.maximum(x.std(0), 1e-3).astype(np.float32)
        xt = torch.as_tensor((x - self.mean) / self.std)
        yt = torch.as_tensor(y, dtype=torch.float32)
        bt = None if base is None else torch.as_tensor(base, dtype=torch.float32)
        opt = torch.optim.Adam(self.net.parameters(), lr=self.params.lr, weight_decay=self.params.weight_decay)
        for _ in range(self.params.epochs):
            order = torch.as_tensor(rng.permutation(len(x)))
            total = 0.0
            for i in range(0, len(x), self.params.batch):
                idx = order[i:i + self.params.batch]
                loss = torch.mean((self._torch_greens(xt[idx], None if bt is None else bt[idx]) - yt[idx]) ** 2)
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += loss.item() * len(idx)
        return float(np.sqrt(total / len(x)))

    def save(self, folder: Path, meta: dict[str, Any]) -> None:
        import torch

        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / "student.pt.tmp"
        torch.save({"net": self.net.state_dict(), "mean": self.mean, "std": self.std}, tmp)
        os.replace(tmp, folder / "student.pt")
        body = json.dumps({**meta, "params": asdict(self.params), "green_s": [self.lo, self.hi],
                           "n_in": len(self.mean)}, indent=1)
        (folder / "meta.json.tmp").write_text(body)
        os.replace(folder / "meta.json.tmp", folder / "meta.json")

    @classmethod
    def load(cls, folder: Path) -> tuple["Student", dict[str, Any]]:
        import torch

        meta = json.loads((folder / "meta.json").read_text())
        p = meta["params"]
        params = DistillParams(**{**p, "ema_cycles": tuple(p["ema_cycles"]), "hidden": tuple(p["hidden"])})
        student = cls(meta["n_in"], meta["n_ramps"], *meta["green_s"], params)
        state = torch.load(folder / "student.pt", weights_only=False)
        student.net.load_state_dict(state["net"])
        student.mean, student.std = state["mean"], state["std"]
        return student, meta


class StudentInputs:
    """What the student reads on a vector env, causally: :class:`Features` of the observation and,
    with a ``base`` controller, that controller's greens (s) from the same cycle's measurements."""

    def __init__(self, params: DistillParams, venv: RampMeteringVectorEnv):
        self.features = Features(params.ema_cycles)
        self.ctx = ControllerContext.from_env(venv)
        self.base = None if params.base is None else make_controller(params.base, self.ctx)
        if self.base is not None:
            self.base.reset(venv.num_envs)
        self.lo, self.hi = float(venv.task.green_min), float(venv.task.green_max)

    def __call__(self, obs: np.ndarray, info: dict) -> tuple[np.ndarray, np.ndarray | None]:
        x = self.features(obs)
        if self.base is None:
            return x, None
        g = self.base.greens(Measurements.from_info(info, self.ctx))
        return np.concatenate([x, ((g - self.lo) / (self.hi - self.lo)).astype(np.float32)], axis=1), g


class StudentActor:
    """The student on a vector env: observations (and its base controller's greens) -> greens (s)."""

    setpoint = None

    def __init__(self, student: Student, venv: RampMeteringVectorEnv):
        self.student = student
        self.inputs = StudentInputs(student.params, venv)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.student.greens(*self.inputs(obs, info))


def teacher_plans(task: SuiteTask, days: Sequence[int], folder: Path, chunk: int = 8) -> np.ndarray:
    """The stochastic plans' greens (days, cycles, ramps) s of training ``days``, computed in chunks
    of ``chunk`` days into ``folder`` (resumable: a chunk on disk is read, not recomputed)."""
    bad = [d for d in days if d not in TRAIN]
    if bad:
        raise ValueError(f"teacher plans are computed on training days only ({TRAIN.start}-...), got {bad[:5]}")
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(0, len(days), chunk):
        part = [int(d) for d in days[i:i + chunk]]
        path = folder / f"{task.name}_plans_{format_seeds(part)}.npz"
        if not path.is_file():
            plan, _ = plan_days(task, part)
            tmp = path.with_suffix(".tmp.npz")
            np.savez(tmp, days=np.array(part), green_s=plan["green_s"])
            os.replace(tmp, path)
        out.append(np.load(path)["green_s"])
    return np.concatenate(out)


def rollout(task: SuiteTask, plans: np.ndarray, days: Sequence[int], draws: Sequence[int], params: DistillParams,
            student: Student | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Runs (day, draw) cases with the teacher's greens (``student`` None) or the student's; returns
    the student's inputs at every cycle (features, base greens (s) or None) and the teacher's green
    (s) for that day and cycle (the labels)."""
    seeds, case_draws = cases(days, draws)
    plan = np.repeat(plans, len(draws), axis=0)  # day-major, as cases()
    venv = RampMeteringVectorEnv(len(seeds), **task.env_options(**ENV_OPTIONS))
    obs, info = venv.reset(seed=seeds, options={"draw": case_draws})
    inputs = StudentInputs(params, venv)
    xs, bs, ys = [], [], []
    rows = np.arange(len(seeds))
    while True:
        x, base = inputs(obs, info)
        label = plan[rows, venv.task.cycle_index]
        xs.append(x)
        bs.append(base)
        ys.append(label.astype(np.float32))
        action = label if student is None else student.greens(x, base)
        obs, _, terminated, truncated, info = venv.step(action)
        if np.all(terminated | truncated):
            break
    return np.concatenate(xs), np.concatenate(ys), None if params.base is None else np.concatenate(bs)


def train(task_name: str, days: Sequence[int], folder: Path, params: DistillParams = DistillParams(),
          draws: Sequence[int] = TRAIN_DRAWS, plans_folder: Path | None = None,
          progress=print) -> Student:
    """Teacher plans on training ``days``, then the student fitted on the teacher's runs and
    ``params.dagger_rounds`` rounds of its own; saved in ``folder`` (student.pt, meta.json)."""
    task = get_task(task_name)
    t0 = time.perf_counter()
    plans = teacher_plans(task, days, plans_folder or folder / "plans")
    t_plans = time.perf_counter() - t0
    progress(f"{task.name}: teacher plans for {len(days)} days in {t_plans:.0f} s")
    rng = np.random.default_rng(params.seed)
    x, y, b = rollout(task, plans, days, draws, params)
    venv = RampMeteringVectorEnv(1, **task.env_options(**ENV_OPTIONS))
    student = Student(x.shape[1], venv.task.n_ramps, venv.task.green_min, venv.task.green_max, params)
    rmse = student.fit(x, y, b, rng)
    progress(f"round 0 (teacher's runs): {len(x)} samples, RMSE {rmse:.2f} s")
    for r in range(params.dagger_rounds):
        xr, yr, br = rollout(task, plans, days, draws, params, student)
        x, y = np.concatenate([x, xr]), np.concatenate([y, yr])
        b = None if b is None else np.concatenate([b, br])
        rmse = student.fit(x, y, b, rng)
        progress(f"round {r + 1} (student's runs added): {len(x)} samples, RMSE {rmse:.2f} s")
    meta = {"task": task.name, "n_ramps": venv.task.n_ramps, "train_days": format_seeds(list(days)),
            "train_draws": format_seeds(list(draws)), "teacher": "stochastic-plan (agents.protocol.stochastic_plan.SEARCH)",
            "env_options": ENV_OPTIONS, "wall_s": {"plans": round(t_plans, 1),
                                                  "total": round(time.perf_counter() - t0, 1)}}
    student.save(folder, meta)
    return student


def distilled_policy(folder: Path, name: str = "distilled-plan") -> Policy:
    """The saved student in ``folder`` as a causal policy (greens in seconds from observations)."""
    student, _ = Student.load(Path(folder))
    return Policy(name, dict(ENV_OPTIONS), lambda venv, seeds: StudentActor(student, venv))


__all__ = ["DistillParams", "ENV_OPTIONS", "Features", "Student", "StudentActor", "TRAIN_DRAWS", "distilled_policy",
           "StudentInputs", "rollout", "teacher_plans", "train"]
