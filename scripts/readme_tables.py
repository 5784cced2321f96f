"""Regenerate every results table of the documentation (and the figures beside them) from the commands behind them.

    python scripts/readme_tables.py --write              # every table: ~1 h of CPU (test days 0-99 for Results)
    python scripts/readme_tables.py --only map-ctm --write   # one table (names: see TABLES)
    python scripts/readme_tables.py --only leaderboard   # without --write: run, and say which blocks would change
    python scripts/readme_tables.py --seeds 0-1 --docs /tmp/x/docs --results /tmp/x/results --figures /tmp/x/figs
    python scripts/readme_tables.py --no-run             # rewrite the blocks from the results already in results/
                                                         # a quick check on a scratch copy (--docs: a copy of docs/)

Each table sits in a page of the documentation site (``docs/``, :attr:`Table.page`) between
``<!-- table: NAME -->`` and ``<!-- /table -->``; the script runs the table's command (the same
``ramp-env`` / script call the page quotes, printed as it runs), writes its results under
``--results``, and with ``--write`` rewrites the block and copies the table's figures into
``--figures`` (without it, nothing shipped changes: it says which blocks differ). Sign convention of every table: TTS gain = no metering minus policy, positive =
less time spent. The policies of each table are listed once, in :data:`POLICIES`: a new policy
(HERO, a tuned controller) is one line there.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]

#: The classical controllers tuned on validation days (baselines/params), and the agent trained on METANET.
TUNED_CLASSICAL = ("alinea-tuned", "pi-alinea-tuned", "ip-tuned", "hero-tuned")
METANET_AGENT = "agents/models/metanet-nominal"
#: The policies of each table, in the order of its rows (Results) or columns (maps, METANET).
#: Add a policy to a table here, one line each.
POLICIES: dict[str, tuple[str, ...]] = {
    "results-ctm": ("no-metering", "fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "hero", *TUNED_CLASSICAL,
                    "mpc", "oracle", "ppo"),
    "map-ctm": ("fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "hero", *TUNED_CLASSICAL, "mpc", "oracle"),
    "results-metanet": ("no-metering", "fixed-time", "alinea", "pi-alinea", "ip", "hero", *TUNED_CLASSICAL, "mpc", "oracle",
                        "ppo", METANET_AGENT),
    "map-metanet": ("fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "hero", *TUNED_CLASSICAL, "mpc", "oracle"),
    "learning-curves": ("no-metering", "hero-tuned", "alinea-tuned"),  # the levels drawn on the learning curves
}
#: How the tables mark the references (as agents.results.MARKS) and name the Godunov-trained agent on METANET.
MARKS = {"mpc": "‡", "oracle": "†"}
METANET_NAMES = {"ppo": "ppo (trained on CTM)", METANET_AGENT: "ppo (trained on METANET)"}


def minus(text: str) -> str:
    """Typographic minus signs, as the documentation prints them."""
    return text.replace("-", "−")


def pm(mean: float, ci: float, fmt: str) -> str:
    return minus(f"{mean:{fmt}} ± {ci:{fmt.lstrip('+')}}")


def read(path: Path) -> dict:
    return json.loads(path.read_text())


def results_table(out: Path) -> str:
    """The Results table of a ``ramp-env compare`` run: TTS, paired gain over no metering (veh h and
    %), share of the oracle's gain, max queue; references marked, footnotes."""
    summary = read(out / "runs.json")["summary"]
    order = POLICIES["results-ctm"]
    rows = sorted(summary, key=lambda r: (r["scenario"] != "nominal", r["scenario"], order.index(r["policy"])
                                          if r["policy"] in order else len(order)))
    lines = ["| scenario | policy | TTS (veh·h) | TTS gain (veh·h) | TTS gain % | share of oracle's gain | max queue (veh) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        name = f"{r['policy']} {MARKS[r['policy']]}" if r["policy"] in MARKS else r["policy"]
        if "tts_diff_vs_ref" in r:
            gain, pct = pm(-r["tts_diff_vs_ref"], r["tts_diff_vs_ref_ci95"], "+.0f"), minus(f"{-r['tts_diff_vs_ref_pct']:+.1f}")
            share = minus(f"{r['share_of_oracle_gain']:.2f}") if "share_of_oracle_gain" in r else "—"
        else:
            gain = pct = share = "—"
        lines.append(f"| {r['scenario']} | {name} | {pm(r['tts'], r['tts_ci95'], '.0f')} | {gain} | {pct} | {share} | "
                     f"{r['max_queue']:.0f} |")
    above = any(r["time_above_storage"] > 0 for r in summary)
    lines += ["", "TTS gain: no metering minus the policy on the same day (paired), positive = less time spent; "
              "mean ± 95 % CI across days. † non-causal hindsight plan (the best plan found, not an optimum); ‡ causal but privileged (reads the "
              "simulator state). " + ("Some policy kept a queue above its storage on some day (see `summary.md`)."
                                      if above else "No policy kept a queue above its storage on any day."),
              "", against_best_classical(out, ("ppo",))]
    return "\n".join(lines) + "\n"


def headline_figures(out: Path) -> dict[str, str]:
    """The README's headline figures from the Results run: each policy's TTS gain % on ``nominal``,
    as the Results table prints it."""
    summary = read(out / "runs.json")["summary"]
    return {r["policy"]: minus(f"{-r['tts_diff_vs_ref_pct']:+.1f}") for r in summary
            if r["scenario"] == "nominal" and "tts_diff_vs_ref_pct" in r}


def replace_headline(text: str, figures: dict[str, str]) -> str:
    """``text`` with every ``<!-- headline: POLICY -->...<!-- /headline -->`` set to ``figures[POLICY]``."""
    def sub(m: re.Match) -> str:
        if m.group(2) not in figures:
            raise ValueError(f"headline: no nominal result for policy {m.group(2)!r}")
        return m.group(1) + figures[m.group(2)] + m.group(3)
    return re.sub(r"(<!-- headline: ([\w-]+) -->).*?(<!-- /headline -->)", sub, text, flags=re.S)


def against_best_classical(out: Path, learned: tuple[str, ...], names: dict[str, str] | None = None) -> str:
    """Per scenario, the causal classical policy (dark signals included) with the lowest mean TTS
    (chosen on these days, which favours it), and each learned policy's paired TTS gain over it (veh h, 95 % CI across
    days) with the days it wins."""
    sys.path.insert(0, str(ROOT))
    from agents.actors import CLASSICAL
    from agents.statistics import paired_difference

    records = read(out / "runs.json")["records"]
    lines = []
    for scen in sorted(dict.fromkeys(r["scenario"] for r in records), key=lambda sc: (sc != "nominal", sc)):
        runs = [r for r in records if r["scenario"] == scen]
        means = {p: sum(r["tts"] for r in runs if r["policy"] == p) / max(1, sum(r["policy"] == p for r in runs))
                 for p in CLASSICAL if any(r["policy"] == p for r in runs)}
        best = min(means, key=means.get)
        for name in (p for p in learned if any(r["policy"] == p for r in runs)):
            d, ci, _, _ = paired_difference(records, scen, best, name)
            by = {r["seed"]: r["tts"] for r in runs if r["policy"] == best}
            won = sum(r["tts"] < by[r["seed"]] for r in runs if r["policy"] == name and r["seed"] in by)
            days = sum(r["policy"] == name and r["seed"] in by for r in runs)
            label = (names or {}).get(name, name)
            lines.append(f"{scen}: {label} against the best causal classical policy on these days ({best}, "
                         f"{means[best]:.0f} veh·h): gain {pm(d, ci, '+.0f')} veh·h ({minus(f'{100 * d / means[best]:+.1f}')} %), "
                         f"fewer veh·h on {won} of {days} days.")
    return "\n\n".join(lines)


def metanet_table(out: Path) -> str:
    """The METANET table: no-metering TTS and every policy's paired gain (% of no metering's TTS,
    95 % CI across days) per scenario."""
    summary = read(out / "runs.json")["summary"]
    policies = [p for p in POLICIES["results-metanet"] if p != "no-metering"]
    names = [METANET_NAMES.get(p, f"{p} {MARKS[p]}" if p in MARKS else p) for p in policies]
    lines = ["| scenario | no-metering TTS (veh·h) | " + " | ".join(names) + " |", "|---" * (2 + len(policies)) + "|"]
    for scen in sorted(dict.fromkeys(r["scenario"] for r in summary), key=lambda sc: (sc != "nominal", sc)):
        by = {r["policy"]: r for r in summary if r["scenario"] == scen}
        ref = by["no-metering"]
        cells = []
        for p in policies:
            r = by.get(p)
            cells.append("—" if r is None else minus(f"{-r['tts_diff_vs_ref_pct']:+.1f} ± {100 * r['tts_diff_vs_ref_ci95'] / ref['tts']:.1f} %"))
        lines.append(f"| {scen} | {pm(ref['tts'], ref['tts_ci95'], '.0f')} | " + " | ".join(cells) + " |")
    lines += ["", "Cells: paired TTS gain over no metering, % of its TTS, positive = less time spent; mean ± 95 % CI across days.",
              "", against_best_classical(out, ("ppo", METANET_AGENT), METANET_NAMES)]
    return "\n".join(lines) + "\n"


def map_table(out: Path) -> str:
    """The regime map's table as ``ramp-env map`` writes it (its ``summary.md``)."""
    return (out / "summary.md").read_text()


def claims_table(out: Path) -> str:
    """The verdict table of ``scripts/reproduce_paper_claims.py``."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from reproduce_paper_claims import VERDICT_RULE, verdict_table

    return verdict_table(read(out.with_suffix(".json"))["verdicts"]) + "\n" + VERDICT_RULE + "\n"


def leaderboard_aggregate(out: Path) -> str:
    """The README's leaderboard: each shipped policy's mean score, from ``ramp-env leaderboard``'s rows."""
    sys.path.insert(0, str(ROOT))
    from agents.protocol.score import aggregate_markdown

    return aggregate_markdown(read(out / "leaderboard.json"))


def score_v2_blocks(rows: list[dict]) -> tuple[str, str]:
    """docs/score_v2.md's tables and the README's score-2 aggregate from the rows of ``ramp-env
    leaderboard --score-version 2`` (the grid references' and the shipped submissions'): per task the
    references; per task and submitted learner the score and paired difference; per policy the
    aggregate, the best classical controllers' beside the learners'."""
    sys.path.insert(0, str(ROOT))
    from agents.protocol.grid_leaderboard import SUBMISSIONS_DIR
    from agents.protocol.grid_score import aggregate, aggregate_markdown, markdown, task_table

    submitted = {p.stem for p in SUBMISSIONS_DIR.glob("*.json")}
    shipped, learned = [r for r in rows if r["policy"] not in submitted], [r for r in rows if r["policy"] in submitted]
    comparisons = {r["comparison"] for r in shipped}
    summary = aggregate_markdown(aggregate([*(r for r in shipped if r["policy"] in comparisons), *learned]))
    return "\n".join([task_table(shipped), markdown(learned), summary]), summary


def score_v2_table(out: Path) -> str:
    """docs/score_v2.md's tables (:func:`score_v2_blocks`)."""
    return score_v2_blocks(read(out / "leaderboard.json")["tasks"])[0]


def score_v2_aggregate(out: Path) -> str:
    """The README's score-2 table (:func:`score_v2_blocks`)."""
    return score_v2_blocks(read(out / "leaderboard.json")["tasks"])[1]


#: The page name of the README (outside docs/).
README = "README"


@dataclass(frozen=True)
class Table:
    """A results table: the command that produces its results (``{seeds}``, ``{out}``, ``{policies}``,
    ``{day}`` filled in), its default days, its results folder, how it is formatted (None: figures
    only), the figures to copy (produced name -> name in docs/figures), the files to copy into docs/,
    and the page of docs/ whose block it rewrites."""

    command: str
    seeds: str
    results: str
    format: Callable[[Path], str] | None
    figures: tuple[tuple[str, str], ...] = ()
    docs: tuple[str, ...] = ()
    page: str = "results.md"


DAY_FIGURES = tuple((f"figures/nominal_day1_{k}.png", f"nominal_day1_{k}.png") for k in ("ramps", "ramp_flows", "setpoints", "spacetime"))
TABLES: dict[str, Table] = {
    "results-ctm": Table("ramp-env compare --seeds {seeds} --policies {policies} --out {out} --day {day} --no-progress", "0-99",
                         "test100", results_table, (("comparison.png", "comparison_ctm.png"), *DAY_FIGURES)),
    "map-ctm": Table("ramp-env map --scenario nominal --seeds {seeds} --policies {policies} --out {out} --no-progress", "0-19",
                     "map", map_table, (("map.png", "map_ctm.png"),)),
    "results-metanet": Table("ramp-env compare --plant metanet --seeds {seeds} --policies {policies} --out {out} --no-progress",
                             "0-19", "metanet", metanet_table, (("comparison.png", "comparison_metanet.png"),)),
    "map-metanet": Table("ramp-env map --plant metanet --scenario nominal --seeds {seeds} --policies {policies} --out {out} "
                         "--no-progress", "0-19", "map_metanet", map_table, (("map.png", "map_metanet.png"),)),
    "paper-claims": Table("python scripts/reproduce_paper_claims.py --seeds {seeds} --out {out}", "0-19",
                          "claims/paper_claims.md", claims_table, docs=("paper_claims.md", "paper_claims.json"),
                          page="reproducing.md"),
    # the per-task table is written at every docs build (agents/doc_tables.py); the README has the aggregate
    "leaderboard": Table("ramp-env leaderboard --out {out}", "", "leaderboard", leaderboard_aggregate,
                         (("leaderboard.png", "leaderboard.png"),), page=README),
    "score-v2": Table("ramp-env leaderboard --score-version 2 --out {out}", "", "leaderboard_v2", score_v2_table,
                      page="score_v2.md"),
    "score-v2-aggregate": Table("ramp-env leaderboard --score-version 2 --out {out}", "", "leaderboard_v2",
                                score_v2_aggregate, page=README),
    "learning-curves": Table("ramp-env plot agents/models --out {out} --references {policies}", "", "learning_curves", None,
                             tuple((f"learning_curves_{k}.png", f"agents/learning_curves_{k}.png")
                                   for k in ("nominal", "nominal-metanet", "lane-drop", "heavy", "incident", "sensor-faults",
                                             "corridor", "nominal-vsl", "lane-drop-vsl", "shared"))),
}


def replace_block(text: str, name: str, body: str, where: str = "the page") -> str:
    """``text`` with the block between ``<!-- table: name -->`` and ``<!-- /table -->`` replaced by ``body``."""
    pattern = re.compile(rf"(<!-- table: {re.escape(name)} -->\n).*?(<!-- /table -->)", re.S)
    if not pattern.search(text):
        raise ValueError(f"{where} has no block '<!-- table: {name} -->' ... '<!-- /table -->'")
    return pattern.sub(lambda m: m.group(1) + body.rstrip("\n") + "\n" + m.group(2), text, count=1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=None, help=f"comma-separated table names; valid: {', '.join(TABLES)}")
    ap.add_argument("--seeds", default=None, help="override every table's days (for a quick check), e.g. 0-1")
    ap.add_argument("--readme", default=str(ROOT / "README.md"),
                    help="the README whose headline figures follow the results-ctm table (default: this repository's)")
    ap.add_argument("--results", default=str(ROOT / "results"), help="folder for the runs (default results/)")
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"), help="where the tables' figures go (default docs/figures)")
    ap.add_argument("--no-run", action="store_true",
                    help="do not run the commands: rewrite the blocks from the results already under --results")
    ap.add_argument("--docs", default=str(ROOT / "docs"),
                    help="the documentation pages to rewrite, and where paper_claims.md and .json go (default docs/)")
    ap.add_argument("--write", action="store_true", help="rewrite the pages and copy the figures (default: only say "
                    "which blocks differ from what the pages hold)")
    args = ap.parse_args()
    names = list(TABLES) if args.only is None else args.only.split(",")
    unknown = [n for n in names if n not in TABLES]
    if unknown:
        ap.error(f"unknown table(s) {unknown}; valid: {list(TABLES)}")
    readme, results, figures, docs = (Path(a).resolve() for a in (args.readme, args.results, args.figures, args.docs))
    os.chdir(ROOT)  # the commands name paths of this repository (agents/models, scripts/)
    for name in names:  # every block must exist before anything runs
        if TABLES[name].format is not None:
            page = readme if TABLES[name].page == README else docs / TABLES[name].page
            replace_block(page.read_text(), name, "", str(page))
    differs: list[str] = []
    ran: set[str] = set()
    for name in names:
        table = TABLES[name]
        seeds = args.seeds or table.seeds
        out = results / table.results
        day = 1 if seeds and 1 in _seed_list(seeds) else _seed_list(seeds)[0] if seeds else 0
        command = table.command.format(seeds=seeds, out=out, policies=",".join(POLICIES.get(name, ())), day=day)
        print(f"[{name}] {command}", file=sys.stderr, flush=True)
        if not args.no_run and command not in ran:  # two tables of one run (score-v2's) run it once
            run(command)
            ran.add(command)
        if table.format is not None:
            page = readme if table.page == README else docs / table.page
            new = replace_block(page.read_text(), name, table.format(out), str(page))
            if new != page.read_text():
                differs.append(name)
                if args.write:
                    page.write_text(new)
        if name == "results-ctm" and args.write:
            readme.write_text(replace_headline(readme.read_text(), headline_figures(out)))
        if not args.write:
            continue
        for produced, final in table.figures:
            if (out / produced).is_file():  # a day figure of a policy mix without setpoints may be absent
                (figures / final).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(out / produced, figures / final)
        for produced in table.docs:
            docs.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(out.parent / produced, docs / produced)
    if args.write:
        print(f"rewrote the tables of {docs}", file=sys.stderr)
    else:
        print(f"blocks that differ from the pages: {differs or 'none'} (--write rewrites them)", file=sys.stderr)
    return 0


def run(command: str) -> None:
    """Run a ``ramp-env`` command in this process (its printed table discarded), or a script with this Python."""
    argv = command.split()
    if argv[0] == "ramp-env":
        sys.path.insert(0, str(ROOT))
        from agents import cli

        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli.main(argv[1:])
        if rc:
            raise SystemExit(f"{command}: exit status {rc}")
    else:
        subprocess.run([sys.executable, *argv[1:]], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)


def _seed_list(text: str) -> list[int]:
    sys.path.insert(0, str(ROOT))
    from agents.seeds import parse_seeds

    return list(parse_seeds(text))


if __name__ == "__main__":
    sys.exit(main())
