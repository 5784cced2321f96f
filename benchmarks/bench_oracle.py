"""Oracle cost: wall seconds per day at the default budget (warm starts included); prints JSON.

    python benchmarks/bench_oracle.py [--days 4] [--scenario nominal]
"""

from __future__ import annotations

import argparse
import json

from agents.bench import oracle_report

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=int, default=4, help="test days planned in one batch")
    ap.add_argument("--scenario", default="nominal")
    args = ap.parse_args()
    print(json.dumps(oracle_report(args.days, args.scenario), indent=2))
