"""Score version 2's submissions: the shipped files check, a tampered record, fingerprint or grid is
refused naming what differs, and ``score --submit`` -> ``leaderboard --score-version 2`` round-trips
on the toy grid (conftest's ``toy_grid``), an outside method's file landing only in ``--submissions``."""

import json
import shutil
from pathlib import Path

import pytest

from agents import cli
from agents.protocol import grid_leaderboard, leaderboard
from agents.protocol.grid_leaderboard import SUBMISSIONS_DIR, check_submission, leaderboard_rows

SHIPPED = sorted(p.stem for p in SUBMISSIONS_DIR.glob("*.json"))


def _shipped(policy: str) -> dict:
    return json.loads((SUBMISSIONS_DIR / f"{policy}.json").read_text())


def _files(folder: Path) -> dict[str, bytes]:
    """The files of ``folder`` (not its lock, ``.lock``) and their bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if not p.name.startswith(".")}


def test_every_registered_agent_ships_a_score_2_submission_that_checks():
    assert SHIPPED == sorted(grid_leaderboard.submittable())
    for policy in SHIPPED:  # the layout and protocol of each, the references of one of its tasks (all: below)
        data = _shipped(policy)
        assert check_submission(data, replay=0, tasks=list(data["tasks"])[:1]) is None, policy


@pytest.mark.slow
@pytest.mark.parametrize("policy", SHIPPED)
def test_every_shipped_score_2_submission_checks_on_every_task_and_replays(policy):
    assert check_submission(_shipped(policy)) is None


@pytest.mark.parametrize("edit, why", [
    (lambda d: d["protocol"].update(sha="0000000000000000"),
     "protocol: run under fingerprint 0000000000000000 (version 2), the shipped protocol's is"),
    (lambda d: d["tasks"]["heavy"].update(fingerprint="0000000000000000"), "task 'heavy': fingerprint 0000000000000000, the grid"),
    (lambda d: d["tasks"]["heavy"].update(references="0000000000000000"), "task 'heavy': references 0000000000000000"),
    (lambda d: d["tasks"]["heavy"]["rule"].update(comparison="alinea"), "task 'heavy': run under the rule"),
    (lambda d: d["tasks"]["heavy"].update(days=list(range(1, 41))), "task 'heavy': days 1-40, the grid references'"),
    (lambda d: d["records"]["heavy"].pop(), "records.heavy: not 40 days x 64 draws"),
    (lambda d: d["records"]["heavy"][3].__setitem__(5, float("nan")), "records.heavy: not 40 days x 64 draws"),
    (lambda d: d["records"].pop("heavy"), "records of tasks"),
    (lambda d: d.pop("protocol"), "no 'protocol' key"),
    (lambda d: d.update(format=7), "score version 2, format 7: this code reads score version 2's format 1"),
    (lambda d: d.pop("score_version"), "a score-1 submission"),
])
def test_a_submission_that_differs_from_the_shipped_protocol_or_references_is_refused_naming_it(edit, why):
    data = _shipped("ppo-residual")
    edit(data)
    assert why in check_submission(data, replay=0)


def test_score_1_names_a_score_2_file_for_what_it_is():
    assert leaderboard.check_submission(_shipped("ppo"), replay=0) == (
        "a score-version-2 submission (ramp-env leaderboard --score-version 2)")


@pytest.mark.slow
def test_a_tampered_record_fails_its_replay_and_is_left_out_the_rest_still_builds(tmp_path):
    forged = _shipped("ppo-residual")
    forged["policy"] = "forged"  # the method stays ppo-residual: its replay gives the real TTS
    forged["records"]["heavy"] = [[t - 300.0 for t in day] for day in forged["records"]["heavy"]]
    (tmp_path / "forged.json").write_text(json.dumps(forged))
    (tmp_path / "broken.json").write_text("{not json")
    rows, left_out = leaderboard_rows(["heavy"], [SUBMISSIONS_DIR, tmp_path], replay=1)
    why = {Path(w.split(": ", 1)[0]).name: w.split(": ", 1)[1] for w in left_out}
    assert set(why) == {"forged.json", "broken.json"}
    assert "task 'heavy' day" in why["forged.json"] and "replayed TTS" in why["forged.json"]
    assert {"ppo-residual", "ppo", "hero-tuned", "stochastic-plan"} <= {r["policy"] for r in rows}
    assert "forged" not in {r["policy"] for r in rows}


@pytest.mark.slow
def test_the_leaderboard_scores_a_submission_from_its_own_records():
    rows, left_out = leaderboard_rows(["heavy"], replay=0)
    assert not left_out
    mine = next(r for r in rows if r["policy"] == "ppo-residual")
    implied = mine["dark_tts"] * (1.0 - mine["delta_tts_pct"] / 100.0)  # the row's mean TTS, veh h
    tts = _shipped("ppo-residual")["records"]["heavy"]
    assert implied == pytest.approx(sum(map(sum, tts)) / (40 * 64), rel=1e-9)
    assert mine["comparison"] == "hero-tuned" and mine["cases"] == 2560 and mine["score_version"] == 2


# ------------------------------------------------------------------ the command line, on the toy grid
def _score(toy: Path, *extra: str) -> int:
    return cli.main(["score", "--policy", "alinea", "--tasks", "nominal", "--references", str(toy), "--no-progress", *extra])


@pytest.mark.slow
def test_submit_then_leaderboard_round_trips_and_writes_only_under_submissions(toy_grid, tmp_path, capsys):
    folder, _ = toy_grid
    before = _files(SUBMISSIONS_DIR)
    subs = tmp_path / "subs"
    assert _score(folder, "--submit", "--name", "my-alinea", "--submissions", str(subs)) == 0
    assert "nominal new" in capsys.readouterr().err
    assert _files(SUBMISSIONS_DIR) == before and list(_files(subs)) == ["my-alinea.json"]
    sub = json.loads((subs / "my-alinea.json").read_text())
    assert sub["score_version"] == 2 and sub["method"] == {"policy": "alinea", "env_options": {}}
    assert sub["tasks"]["nominal"]["days"] == [150, 151] and sub["tasks"]["nominal"]["draws"] == [0, 1, 2]
    assert _score(folder, "--submit", "--name", "my-alinea", "--submissions", str(subs)) == 0
    assert "nominal unchanged" in capsys.readouterr().err  # the same run: the file's records stay

    board = tmp_path / "board"
    assert cli.main(["leaderboard", "--score-version", "2", "--references", str(folder), "--tasks", "nominal",
                     "--submissions", str(subs), "--out", str(board)]) == 0
    out = capsys.readouterr()
    rows = {r["policy"]: r for r in json.loads((board / "leaderboard.json").read_text())["tasks"]}
    drop = {"policy"}
    assert {k: v for k, v in rows["my-alinea"].items() if k not in drop} == {k: v for k, v in rows["alinea"].items() if k not in drop}
    assert "| nominal | my-alinea |" in out.out and "Policies on 1 task:" in out.out
    assert all("protocol: run under fingerprint" in line for line in out.err.splitlines() if line.startswith("left out"))


@pytest.mark.parametrize("extra, why", [
    ((), "--submit: one shipped policy name of ['ppo', 'ppo-shared', 'recurrent-ppo', 'ppo-residual', 'es-residual', 'es-shared', 'mpc'], got ['alinea']"),
    (("--name", "hero-tuned"), "--name: 'hero-tuned' is a shipped policy's name"),
    (("--name", "stochastic-plan"), "--name: 'stochastic-plan' is a shipped policy's name"),
    (("--name", "a b"), "--name: 'a b': letters, digits"),
    (("--name", "mine", "--submissions", str(SUBMISSIONS_DIR)), "is the shipped submissions' folder"),
])
def test_submit_refuses_before_anything_runs(toy_grid, extra, why, capsys):
    assert _score(toy_grid[0], "--submit", *extra) == 2
    assert why in capsys.readouterr().err


def test_submit_keeps_a_file_of_another_method(toy_grid, tmp_path, capsys):
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "mine.json").write_text("{not json")
    assert _score(toy_grid[0], "--submit", "--name", "mine", "--submissions", str(subs)) == 2
    assert "mine.json exists and is not JSON" in capsys.readouterr().err
    shutil.copyfile(SUBMISSIONS_DIR / "ppo.json", subs / "mine.json")
    assert _score(toy_grid[0], "--submit", "--name", "mine", "--submissions", str(subs)) == 2
    err = capsys.readouterr().err
    assert "mine.json exists and holds the method {'policy': 'ppo'" in err and "it is kept" in err
    assert (subs / "mine.json").read_bytes() == (SUBMISSIONS_DIR / "ppo.json").read_bytes()


def test_a_resubmission_replaces_its_tasks_and_keeps_the_others(tmp_path):
    records = [{"policy": "ppo", "task": "heavy", "seed": d, "draw": k, "tts": t}
               for d, row in zip(range(40), _shipped("ppo")["records"]["heavy"]) for k, t in enumerate(row)]
    shutil.copyfile(SUBMISSIONS_DIR / "ppo.json", tmp_path / "ppo.json")
    records[0]["tts"] += 1.0
    path, note = grid_leaderboard.write_submission("ppo", records, tmp_path)
    assert note == f"heavy replaced; 8 tasks kept ({', '.join(t for t in _shipped('ppo')['tasks'] if t != 'heavy')})"
    new = json.loads(path.read_text())
    assert new["records"]["heavy"][0][0] == records[0]["tts"]
    assert list(new["tasks"]) == list(_shipped("ppo")["tasks"])  # in the file's order
    assert new["records"]["nominal"] == _shipped("ppo")["records"]["nominal"]


def test_the_leaderboard_without_grid_references_says_so(tmp_path, capsys):
    assert cli.main(["leaderboard", "--score-version", "2", "--references", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"no references in {tmp_path}" in err and "ramp-env references --grid --tasks" in err


@pytest.mark.slow
def test_the_readme_and_docs_score_2_tables_are_the_shipped_submissions():
    from conftest import ROOT, load_script
    from agents.protocol.stochastic_plan import shipped_tasks

    docs, readme = load_script("readme_tables").score_v2_blocks(leaderboard_rows(shipped_tasks(), replay=0)[0])
    block = (lambda text, name: text.split(f"<!-- table: {name} -->\n")[1].split("<!-- /table -->")[0])
    assert block((ROOT / "README.md").read_text(), "score-v2-aggregate") == readme, (
        "README.md's score-2 table differs from the shipped submissions: python scripts/readme_tables.py "
        "--only score-v2-aggregate --write")
    assert block((ROOT / "docs" / "score_v2.md").read_text(), "score-v2") == docs, (
        "docs/score_v2.md's tables differ from the shipped submissions: python scripts/readme_tables.py --only score-v2 --write")
