"""The commands of the benchmark protocol: ``tasks``, ``references``, ``score`` and ``leaderboard``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable

from agents import seeds as seed_ranges
from agents.cli.common import AddParser, command_line, messages, no_progress_option


def add_tasks(add_parser: AddParser) -> None:
    """``tasks``: the suite's tasks."""
    p = add_parser("tasks", help="the benchmark suite's tasks (names for --task), as a Markdown table")
    p.set_defaults(func=cmd_tasks)


def cmd_tasks(args: argparse.Namespace) -> int:
    """Print the suite's tasks (:func:`ramp_env.suite.tasks_markdown`, the table of docs/tasks.md)."""
    from ramp_env.suite import tasks_markdown

    print(tasks_markdown(), end="")
    return 0


def add_references(add_parser: AddParser) -> None:
    """``references``: the references of suite tasks (score 1's, or with ``--grid`` score 2's)."""
    from agents.protocol.references import SETUP

    p = add_parser("references", help="compute the references of suite tasks (dark signals, best known plan, "
                                      "every shipped causal policy) into --out, one checkpoint a day")
    p.add_argument("--tasks", default="all", help="comma-separated task names or 'all' (only these are recomputed)")
    p.add_argument("--days", default=None, help=f"test days (default {SETUP.days}, the same for every task; with "
                   "--grid the protocol's)")
    p.add_argument("--grid", action="store_true", help="score version 2's references: the demand-knowing stochastic "
                   "plan and the classical controllers on the frozen protocol's (day, draw) grid (docs/protocol.md)")
    p.add_argument("--out", default=None, help="folder of the references and of the per-day checkpoints an "
                   "interrupted run resumes from (default results/references, with --grid results/grid); merged "
                   "with what is there")
    p.add_argument("--update-shipped", action="store_true", help="also merge them into the shipped references "
                   "(agents/protocol/data/references/: a day's reference only improves, no day is dropped)")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS", help="run the days as Ray tasks: "
                   "on a local Ray of this machine's CPUs (no ADDRESS), or on the cluster at ADDRESS (auto, HOST:PORT); "
                   "the same numbers as the serial run, each finished day checkpointed (the ray extra)")
    no_progress_option(p, "messages")
    p.set_defaults(func=cmd_references)


def cmd_references(args: argparse.Namespace) -> int:
    """Run ``references`` (score 1's references; with ``--grid``, :func:`cmd_grid_references`)."""
    from agents.protocol.references import REFERENCES_DIR, checkpoint_dir, checkpointed_days, compute, parse_days
    from ramp_env.suite import task_names

    if args.grid:
        return cmd_grid_references(args)

    names, days = task_names(args.tasks), parse_days(args.days)
    out = Path(args.out or "results/references")
    start = time.perf_counter()
    try:
        written = compute(names, days, out=out, ship=args.update_shipped, ray=args.ray,
                          progress=messages(not args.no_progress))
    except KeyboardInterrupt:
        kept = {n: finished for n in names if (finished := checkpointed_days(n, out))}
        print("ramp-env: interrupted; finished days kept in " + (", ".join(
            f"{checkpoint_dir(n, out)} ({len(v)} day{'s' * (len(v) != 1)})" for n, v in kept.items()) or "none (no day had finished)")
              + "; the same command resumes there", file=sys.stderr)
        return 130
    print(f"wrote {', '.join(str(p) for pair in written for p in pair)} in {time.perf_counter() - start:.0f} s"
          + ("" if args.update_shipped else f" (the shipped references in {REFERENCES_DIR} change only with --update-shipped)"),
          file=sys.stderr)
    return 0


def cmd_grid_references(args: argparse.Namespace) -> int:
    """``references --grid``: the score-2 references on the frozen protocol's (day, draw) grid."""
    from agents.protocol import stochastic_plan
    from agents.protocol.grid_score import protocol
    from ramp_env.suite import task_names

    proto = protocol()
    names = task_names(args.tasks)
    days = seed_ranges.parse_seeds(args.days or proto["test_days"])
    out = Path(args.out or stochastic_plan.RESULTS_DIR)
    start = time.perf_counter()
    try:
        written = stochastic_plan.compute(names, days, list(range(proto["test_draws"])), out=out, ray=args.ray,
                                          progress=messages(not args.no_progress))
    except KeyboardInterrupt:
        print(f"ramp-env: interrupted; finished days kept in {out}/<task>.days/; the same command resumes there", file=sys.stderr)
        return 130
    if args.update_shipped:
        written += [p for n in names for p in stochastic_plan.ship(n, out)]
    print(f"wrote {', '.join(map(str, written))} in {time.perf_counter() - start:.0f} s"
          + ("" if args.update_shipped else f" (the shipped ones in {stochastic_plan.GRID_DIR} change only with "
                                            "--update-shipped)"), file=sys.stderr)
    return 0


def add_score(add_parser: AddParser) -> None:
    """``score``: normalized scores of policies on suite tasks."""
    p = add_parser("score", help="normalized scores of policies on suite tasks against the shipped references")
    p.add_argument("--policy", required=True, help="comma-separated policy names or PPO model folders")
    p.add_argument("--tasks", default="shipped", help="comma-separated task names, 'all', or 'shipped' (default: "
                                                      "every task whose references ship)")
    p.add_argument("--json", action="store_true", help="print the scores as JSON instead of a markdown table")
    p.add_argument("--out", default=None, help="also write the records (runs.json, runs.csv) and the table here")
    p.add_argument("--submit", action="store_true", help="write the records as a verifiable submission: of a shipped "
                   "agent into the shipped folder (score 2: agents/protocol/data/submissions_v2/, any agent or mpc, the "
                   "tasks run replacing the file's; score 1: data/submissions/, ppo-shared, recurrent-ppo, ppo-residual, es-residual or es-shared), "
                   "or with --name of your own method into --submissions")
    p.add_argument("--name", default=None, help="with --submit: the name your method's submission and rows carry")
    p.add_argument("--references", default=None, help="the references' folder (default: the shipped ones; a task "
                   "file's: ramp-env references --tasks FILE --out DIR)")
    p.add_argument("--score-version", type=int, choices=(1, 2), default=2, help="2 (default): the (day, draw) grid "
                   "against the demand-knowing stochastic plan (docs/protocol.md); 1: the test days against the best "
                   "known plan (docs/references_and_score.md)")
    p.add_argument("--submissions", default=None, help="with --submit --name: the folder of the submission (default "
                   "results/submissions_v2, with --score-version 1 results/submissions; show it with ramp-env "
                   "leaderboard --submissions DIR)")
    no_progress_option(p, "messages")
    p.set_defaults(func=cmd_score)


def _scores(run_scores: Callable[..., tuple[list[dict], list[dict], list[str]]], markdown: Callable[[list[dict]], str],
            policies: list[str], tasks: list[str], args: argparse.Namespace, **where: Any
            ) -> tuple[list[dict], list[dict], list[str], str]:
    """The rows, records and skipped runs of ``run_scores`` (score 1's or 2's, with ``where`` its
    references), each skipped run named on stderr, and their ``markdown`` table, written with the
    records to ``--out`` if given; ValueError if no policy runs on the tasks."""
    from agents.results import write_results

    rows, records, skipped = run_scores(policies, tasks, progress=messages(not (args.json or args.no_progress)), **where)
    for why in skipped:
        print(f"skipped: {why}", file=sys.stderr)
    if not rows:
        raise ValueError("none of the policies runs on these tasks")
    table = markdown(rows)
    if args.out:
        write_results(records, rows, Path(args.out), markdown=table)
    return rows, records, skipped, table


def check_submit(args: argparse.Namespace, policies: list[str], submittable: list[str], shipped: Path) -> Path:
    """The folder ``--submit`` writes to (``shipped``, or with ``--name`` ``--submissions``, by default
    ``results/<the shipped folder's name>``, never the shipped one); ValueError, before anything
    runs, unless one ``submittable`` policy is given (with ``--name``: one policy of any kind, the name free)."""
    from agents.protocol.leaderboard import check_name

    if args.name is None:
        if len(policies) != 1 or policies[0] not in submittable:
            raise ValueError(f"--submit: one shipped policy name of {submittable}, got {policies} "
                             "(your own method: --submit --name NAME)")
        return shipped
    if len(policies) != 1:
        raise ValueError(f"--submit --name: one policy, got {policies}")
    check_name(args.name)
    folder = Path(args.submissions or Path("results") / shipped.name)
    if folder.resolve() == shipped.resolve():
        raise ValueError(f"--submissions: {folder} is the shipped submissions' folder; your method's goes elsewhere")
    return folder


def cmd_score(args: argparse.Namespace) -> int:
    """Run ``score`` under score version 1 (the test days, against the best known plan), or 2 (:func:`cmd_grid_score`)."""
    from agents.protocol.leaderboard import SUBMISSIONS_DIR, submittable, write_submission
    from agents.protocol.references import REFERENCES_DIR, shipped_tasks
    from agents.protocol.score import aggregate, markdown, run_scores
    from ramp_env.suite import task_names

    if args.score_version == 2:
        return cmd_grid_score(args)
    references = Path(args.references or REFERENCES_DIR)
    tasks = shipped_tasks(references) if args.tasks == "shipped" else task_names(args.tasks)
    policies = [p for p in args.policy.split(",") if p]
    folder = check_submit(args, policies, submittable(), SUBMISSIONS_DIR) if args.submit else None
    rows, records, skipped, table = _scores(run_scores, markdown, policies, tasks, args, references=references)
    if args.submit:
        if args.name is None:
            path = write_submission(policies[0], records, skipped, command=command_line(args))
        else:
            path = write_submission(policies[0], records, skipped, folder, command_line(args), name=args.name,
                                    references=references)
        print(f"wrote {path}", file=sys.stderr)
    print(json.dumps({"tasks": rows, "aggregate": aggregate(rows), "skipped": skipped}) if args.json else table)
    return 0


def cmd_grid_score(args: argparse.Namespace) -> int:
    """``score`` under score version 2 (the default): the (day, draw) grid, against the stochastic plan."""
    from agents.protocol import grid_leaderboard, grid_score, stochastic_plan
    from ramp_env.suite import task_names

    directory = Path(args.references) if args.references else stochastic_plan.GRID_DIR
    tasks = stochastic_plan.shipped_tasks(directory) if args.tasks == "shipped" else task_names(args.tasks)
    policies = [p for p in args.policy.split(",") if p]
    if args.submit:  # the target checked before anything runs
        folder = check_submit(args, policies, grid_leaderboard.submittable(), grid_leaderboard.SUBMISSIONS_DIR)
        grid_leaderboard.target(policies[0], args.name, folder, references=directory)
    rows, records, skipped, table = _scores(grid_score.run_scores, grid_score.markdown, policies, tasks, args,
                                            directory=directory)
    if args.submit:
        path, note = grid_leaderboard.write_submission(policies[0], records, folder, command_line(args), args.name, directory)
        print(f"wrote {path} ({note}; show it with ramp-env leaderboard --score-version 2"
              f"{'' if args.name is None else ' --submissions ' + str(folder)})", file=sys.stderr)
    print(json.dumps({"score_version": 2, "tasks": rows, "aggregate": grid_score.aggregate(rows), "skipped": skipped})
          if args.json else table)
    return 0


def add_leaderboard(add_parser: AddParser) -> None:
    """``leaderboard``: the scores of every shipped policy and submission."""
    p = add_parser("leaderboard", help="scores of every shipped policy and verified submission from the shipped "
                                       "references (no runs but the submissions' sampled replays)")
    p.add_argument("--tasks", default="shipped", help="comma-separated task names, 'all', or 'shipped' (default)")
    p.add_argument("--score-version", type=int, choices=(1, 2), default=1, help="1 (default): the test days against "
                   "the best known plan, submissions of agents/protocol/data/submissions/; 2: the (day, draw) grid "
                   "against the stochastic plan, beside each task's best classical controller, submissions of "
                   "data/submissions_v2/")
    p.add_argument("--out", default=None, help="folder for leaderboard.md, .json, .png (default results/leaderboard, "
                   "with --score-version 2 results/leaderboard_v2)")
    p.add_argument("--references", default=None, help="the references' folder (default: the shipped ones of the score "
                   "version)")
    p.add_argument("--submissions", action="append", default=[], metavar="DIR",
                   help="also the submissions in DIR (ramp-env score --submit --name ...), checked like the shipped "
                        "ones; repeatable")
    p.set_defaults(func=cmd_leaderboard)


def cmd_leaderboard(args: argparse.Namespace) -> int:
    """Run ``leaderboard``: write and print the table, its JSON and its figure (score 1's, or with
    ``--score-version 2`` score 2's: :mod:`agents.protocol.grid_leaderboard`)."""
    from agents.protocol import grid_leaderboard, grid_score, leaderboard, references as refs, score, stochastic_plan
    from ramp_env.suite import task_names

    v2 = args.score_version == 2
    where = Path(args.references or (stochastic_plan.GRID_DIR if v2 else refs.REFERENCES_DIR))
    tasks = (stochastic_plan if v2 else refs).shipped_tasks(where) if args.tasks == "shipped" else task_names(args.tasks)
    if not tasks:
        raise ValueError(f"no references in {where}: make them with `ramp-env references{' --grid' * v2} --tasks ...`")
    board = grid_leaderboard if v2 else leaderboard
    rows, left_out = board.leaderboard_rows(tasks, [board.SUBMISSIONS_DIR, *(Path(d) for d in args.submissions)],
                                            references=where)
    for why in left_out:
        print(f"left out {why}", file=sys.stderr)
    out = Path(args.out or f"results/leaderboard{'_v2' * v2}")
    out.mkdir(parents=True, exist_ok=True)
    table = (grid_leaderboard if v2 else score).markdown(rows)
    (out / "leaderboard.md").write_text(table)
    (out / "leaderboard.json").write_text(json.dumps({"score_version": 2, "tasks": rows, "aggregate": grid_score.aggregate(rows)}
                                                     if v2 else rows, indent=1) + "\n")
    score.plot_scores(rows, out / "leaderboard.png", "Score version 2: against the demand-knowing stochastic plan "
                      "(0 dark signals, 1 the plan)" if v2 else None)
    print(table)
    print(f"wrote {out / 'leaderboard.md'}, {out / 'leaderboard.json'}, {out / 'leaderboard.png'}", file=sys.stderr)
    return 0
