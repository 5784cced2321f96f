"""A traffic engineer's own motorway through the whole protocol: a task file from `tune` through
`references` (2 days) to `score`, a submission and a leaderboard row, writing only under a
temporary folder."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from agents import cli
from ramp_env.suite import FILE_TASKS, TASK_FILE_KEYS, get_task, load_task_file

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "my_motorway"


def _git_status() -> str:
    return subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout


@pytest.fixture
def road(tmp_path):
    shutil.copytree(EXAMPLE, tmp_path / "road", ignore=shutil.ignore_patterns("tuned"))
    yield tmp_path / "road" / "task.toml"
    FILE_TASKS.clear()


@pytest.mark.slow
def test_a_task_file_goes_from_tune_to_a_leaderboard_row(road, tmp_path, monkeypatch, capsys):
    before = _git_status()
    monkeypatch.chdir(tmp_path)  # every default output folder (results/) lands here too
    hand_written = f"{ROOT / 'examples' / 'score_your_own' / 'hand_written.py'}:make"
    steps = [
        ["tune", "--task", str(road), "--policy", "alinea", "--trials", "3", "--days", "2", "--out",
         str(road.parent / "tuned"), "--no-progress"],
        ["references", "--tasks", str(road), "--days", "0-1", "--out", "refs", "--no-progress"],
        ["score", "--score-version", "1", "--policy", hand_written, "--tasks", str(road), "--references", "refs", "--submit", "--name", "mine",
         "--no-progress"],
        ["leaderboard", "--tasks", str(road), "--references", "refs", "--submissions", "results/submissions",
         "--out", "board"],
        ["evaluate", "--task", str(road), "--policy", "alinea-tuned,no-metering", "--seeds", "0-1", "--out", "eval",
         "--no-progress"],
    ]
    for argv in steps:
        assert cli.main(argv) == 0, argv
    refs = json.loads((tmp_path / "refs" / "my-peak.json").read_text())
    assert refs["days"] == [0, 1] and "alinea-tuned" in refs["policies"] and "hero-tuned" not in refs["policies"]
    rows = json.loads((tmp_path / "board" / "leaderboard.json").read_text())
    assert {"mine", "alinea-tuned", "reference", "no-metering"} <= {r["policy"] for r in rows}
    assert {r["task"] for r in rows} == {"my-peak"}
    assert "left out" not in capsys.readouterr().err  # the shipped submissions are for other tasks: passed over
    evaluated = json.loads((tmp_path / "eval" / "runs.json").read_text())["records"]
    assert {r["task"] for r in evaluated} == {"my-peak"} and len(evaluated) == 4
    assert cli.main(["card", "--task", str(road), "--seeds", "100"]) == 0
    assert "(`network.toml` network)" in capsys.readouterr().out
    assert _git_status() == before


def test_a_task_file_never_writes_into_the_package(road, tmp_path, capsys):
    assert cli.main(["tune", "--task", str(road), "--policy", "alinea", "--trials", "1", "--days", "1",
                     "--update-shipped", "--out", str(tmp_path / "t")]) == 2
    assert "never into the package" in capsys.readouterr().err
    assert cli.main(["references", "--tasks", str(road), "--days", "0", "--update-shipped", "--out",
                     str(tmp_path / "r"), "--no-progress"]) == 2
    assert "task files: their references go to --out only" in capsys.readouterr().err


@pytest.mark.parametrize("edit,message", [
    ({"name": "nominal"}, "a suite task's"),
    ({"name": "bad name"}, "name: required"),
    ({"colour": "red"}, r"unknown key\(s\) \['colour'\]"),
    ({"options": {"scenario": "scenario.toml", "network": "network.toml", "demand_scale": -1}}, r"\[options\]"),
    ({"options": {"scenario": "scenario.toml", "observation": "rich"}}, "agent's choice"),
    ({"options": {"scenario": "nowhere.toml"}}, r"\[options\]"),
])
def test_a_bad_task_file_names_the_file_and_the_key(road, edit, message):
    import tomllib

    data = {**tomllib.loads(road.read_text()), **edit}
    lines = [f"{k} = {json.dumps(v)}" for k, v in data.items() if not isinstance(v, dict)]
    lines += ["[options]", *(f"{k} = {json.dumps(v)}" for k, v in data["options"].items())]
    road.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=message) as err:
        load_task_file(road)
    assert str(road) in str(err.value)


def test_the_files_schemas_are_on_the_page_from_the_validators():
    from agents.doc_tables import GENERATED

    page = (ROOT / "docs" / "your_own_motorway.md").read_text()
    for snippet in ("task-file", "network-schema", "scenario-schema"):
        assert f"{{include}} _generated/{snippet}.md" in page, snippet
    assert all(f"| `{key}` |" in GENERATED["task-file"]() for key in TASK_FILE_KEYS)
    assert "[[onramps]]" in GENERATED["network-schema"]() and "[variation]" in GENERATED["scenario-schema"]()
    assert get_task(str(EXAMPLE / "task.toml")).name == "my-peak"
    FILE_TASKS.clear()
