"""An outside method through the whole protocol: a factory given as PKG.MODULE:FACTORY or
path/to/file.py:FACTORY is scored like any policy, with the numbers the harness gives the same actor."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agents import cli
from agents.evaluation import run_task
from agents.protocol.references import load
from agents.protocol.score import run_scores
from agents.registry import MethodView, resolve_policy
from agents.rollout import Policy
from conftest import doc_block

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "score_your_own"


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _direct(module, name: str) -> Policy:
    """The example's actor run through the harness as a Policy built by hand."""
    def build(venv, seeds):
        actor = module.make(MethodView.of(venv))
        if hasattr(actor, "reset"):
            actor.reset(list(seeds))
        return actor

    return Policy(name, dict(getattr(module.make, "env_options", {})), build)


@pytest.mark.parametrize("example,tasks", [("hand_written", ["nominal", "heavy"]), ("torch_mlp", ["nominal"])])
def test_an_example_scored_as_file_factory_gets_the_harness_numbers(example, tasks):
    spec = f"{EXAMPLES / example}.py:make"
    rows, records, skipped = run_scores([spec], tasks)
    assert not skipped and [r["task"] for r in rows] == tasks
    module = _module(example)
    for task in tasks:
        days = load(task)[0]["days"]
        direct = {r["seed"]: r["tts"] for r in run_task(_direct(module, "direct"), task, days)[0]}
        scored = {r["seed"]: r["tts"] for r in records if r["task"] == task}
        assert scored == direct, task
        assert all(r["policy"] == spec for r in records)


def test_an_importable_module_factory_is_a_policy_and_may_ask_only_for_agent_options(tmp_path, monkeypatch):
    (tmp_path / "my_method.py").write_text(
        "import numpy as np\n"
        "class Constant:\n"
        "    def __init__(self, view): self.n = view.single_action_space.shape[0]\n"
        "    def act(self, obs, infos): return np.full((obs.shape[0], self.n), 22.0, np.float32)\n"
        "def make(view): return Constant(view)\n"
        "make.env_options = {'action': 'seconds'}\n"
        "def cheat(view): return Constant(view)\n"
        "def peek(view): return view.task  # the simulator is not there to read\n"
        "cheat.env_options = {'action': 'seconds', 'demand_scale': 0.5}\n"
        "not_an_actor = lambda view: 42\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("my_method", None)
    _, records, _ = run_scores(["my_method:make"], ["nominal", "heavy"])  # as `ramp-env score --policy my_method:make`
    for task in ("nominal", "heavy"):
        days = load(task)[0]["days"]
        fixed = {r["seed"]: r["tts"] for r in run_task(Policy("fixed", {"action": "seconds"}, lambda venv, seeds: type(
            "A", (), {"act": lambda self, o, i: __import__("numpy").full((o.shape[0], 3), 22.0, "float32")})()), task,
            days)[0]}
        assert {r["seed"]: r["tts"] for r in records if r["task"] == task} == fixed, task
    with pytest.raises(ValueError, match=r"\['demand_scale'\]: traffic"):
        resolve_policy("my_method:cheat", "nominal")
    with pytest.raises(ValueError, match="no act"):
        run_task("my_method:not_an_actor", "nominal", [0])
    with pytest.raises(AttributeError, match="task"):  # a method sees no simulator: nothing of the day to come
        run_task("my_method:peek", "nominal", [0])
    with pytest.raises(ValueError, match="no callable 'nowhere'"):
        resolve_policy("my_method:nowhere", "nominal")
    with pytest.raises(ValueError, match="cannot import"):
        resolve_policy("no_such_module_here:make", "nominal")


@pytest.mark.slow
def test_the_cli_scores_a_file_factory(capsys):
    spec = f"{EXAMPLES / 'hand_written'}.py:make"
    assert cli.main(["score", "--policy", spec, "--tasks", "nominal", "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tasks"][0]["policy"] == spec and out["tasks"][0]["score"] is not None


def test_a_model_folder_of_your_own_sb3_code_needs_only_model_zip(tmp_path):
    """An SB3 model with a custom network, saved by the user's own code (no meta.json, no
    vecnormalize.pkl): the training env options' defaults, observations as the env gives them."""
    from stable_baselines3 import PPO

    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

    (tmp_path / "mine").mkdir()
    PPO("MlpPolicy", RampMeteringVecEnv(2), n_steps=8, batch_size=8, policy_kwargs={"net_arch": [8]},
        seed=0).save(tmp_path / "mine" / "model.zip")
    records = run_task(str(tmp_path / "mine"), "nominal", [0])[0]
    assert records[0]["tts"] > 0 and records[0]["policy"] == str(tmp_path / "mine")


def test_a_model_is_checked_against_every_task_before_any_runs(monkeypatch):
    import agents.protocol.score as score

    ran = []
    monkeypatch.setattr(score, "run_task", lambda *a, **k: ran.append(a) or ([], None))
    model = str(Path(__file__).resolve().parents[1] / "agents" / "models" / "nominal")
    with pytest.raises(ValueError, match=r"on task 'sensor-faults': the model's observation space has shape \(56,\), "
                                         r"the env's \(84,\)"):
        run_scores([model], ["nominal", "sensor-faults"])
    assert ran == []


def test_a_bad_meta_json_names_its_field(tmp_path):
    import shutil

    folder = tmp_path / "m"
    shutil.copytree(Path(__file__).resolve().parents[1] / "agents" / "models" / "nominal", folder,
                    ignore=shutil.ignore_patterns("checkpoints", "tb", "eval"))
    meta = json.loads((folder / "meta.json").read_text())
    for broken, message in (({k: v for k, v in meta.items() if k != "env_options"}, "'env_options'"),
                            ({**meta, "algo": "dqn"}, "'algo' 'dqn' is not one of"),
                            ({**meta, "timesteps": "many"}, "'timesteps' must be a int")):
        (folder / "meta.json").write_text(json.dumps(broken))
        with pytest.raises(ValueError, match=message):
            resolve_policy(str(folder), "nominal")
    (folder / "meta.json").write_text("{oops")
    with pytest.raises(ValueError, match="meta.json: not JSON"):
        resolve_policy(str(folder), "nominal")


@pytest.mark.slow
def test_your_own_submission_reaches_the_leaderboard_beside_the_shipped_rows(tmp_path, capsys):
    spec = f"{EXAMPLES / 'hand_written'}.py:make"
    subs = tmp_path / "subs"
    assert cli.main(["score", "--score-version", "1", "--policy", spec, "--tasks", "nominal,heavy", "--submit", "--name", "local-feedback",
                     "--submissions", str(subs), "--no-progress"]) == 0
    sub = json.loads((subs / "local-feedback.json").read_text())
    assert sub["method"]["policy"] == spec and {r["policy"] for r in sub["records"]} == {"local-feedback"}
    assert cli.main(["leaderboard", "--submissions", str(subs), "--out", str(tmp_path / "board")]) == 0
    rows = json.loads((tmp_path / "board" / "leaderboard.json").read_text())
    mine = {r["task"] for r in rows if r["policy"] == "local-feedback"}
    assert mine == {"nominal", "heavy"} and {"ppo-residual", "hero-tuned"} <= {r["policy"] for r in rows}
    capsys.readouterr()
    assert cli.main(["score", "--score-version", "1", "--policy", spec, "--tasks", "nominal", "--submit", "--name", "hero-tuned"]) == 2
    assert "a shipped policy's name" in capsys.readouterr().err


def test_the_model_folder_page_names_every_key_loading_reads():
    from agents.model_folder import META_KEYS

    page = (Path(__file__).resolve().parents[1] / "docs" / "training.md").read_text()
    for key in META_KEYS:
        assert f"| `{key}` |" in page, key


@pytest.mark.slow
def test_a_registered_name_runs_like_a_shipped_one():
    """docs/getting_started.md's registration, in a fresh interpreter (a name is the process's):
    the score runs it under its name with the factory's numbers; a taken name is refused."""
    checks = """
from agents.evaluation import run_task
from agents.registry import policy_names
assert policy_names()[-1] == "my-feedback" and not skipped
assert {r["policy"] for r in records} == {"my-feedback"}
assert {r["seed"]: r["tts"] for r in records} == {r["seed"]: r["tts"] for r in run_task(SPEC, "nominal", [r["seed"] for r in records])[0]}
for taken in ("my-feedback", "ppo", "alinea", "a:b"):
    try:
        register(AgentKind(taken, lambda scenario, task: None))
    except ValueError:
        continue
    raise AssertionError(f"{taken!r} registered")
"""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-c", doc_block("register-your-method") + checks], cwd=ROOT, env=env, check=True)
