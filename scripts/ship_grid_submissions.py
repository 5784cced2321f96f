"""Score-2 submissions from the records of a finished ``ramp-env score --out DIR`` run, without rerunning it.

    python scripts/ship_grid_submissions.py results/score_v2/runs.json            # the shipped agents' files
    python scripts/ship_grid_submissions.py runs.json --policies ppo --out /tmp/s  # one agent, elsewhere

Each policy's records go through :func:`agents.protocol.grid_leaderboard.write_submission`, the
function behind ``ramp-env score --policy P --submit``: into ``agents/protocol/data/submissions_v2/``
by default, merged by task as a ``--submit`` run would be. The files name this machine as where the
records were made: run it on the machine that ran the score (a check replays sampled cases within
:data:`agents.protocol.leaderboard.REPLAY_RTOL`, the tight tolerance on that machine), and give the
run's command with ``--command``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The run behind docs/score_v2.md's tables (the command that page quotes).
SCORE_V2_RUN = "ramp-env score --policy ppo,ppo-residual,recurrent-ppo,ppo-shared --tasks shipped --out results/score_v2"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", help="the runs.json of a ramp-env score --out run (score version 2)")
    ap.add_argument("--policies", default=None, help="comma-separated policies of the records to submit (default: all)")
    ap.add_argument("--out", default=None, help="the submissions' folder (default: the shipped one)")
    ap.add_argument("--command", default=SCORE_V2_RUN, help="the command that made the records (default: docs/score_v2.md's run)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from agents.protocol.grid_leaderboard import SUBMISSIONS_DIR, write_submission

    records = json.loads(Path(args.runs).read_text())["records"]
    found = list(dict.fromkeys(r["policy"] for r in records))
    policies = found if args.policies is None else args.policies.split(",")
    missing = [p for p in policies if p not in found]
    if missing:
        ap.error(f"--policies: {missing} have no records in {args.runs}; it has {found}")
    for policy in policies:
        path, note = write_submission(policy, [r for r in records if r["policy"] == policy], Path(args.out or SUBMISSIONS_DIR),
                                      f"{args.command} (records submitted by scripts/ship_grid_submissions.py)")
        print(f"wrote {path} ({note})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
