"""Simulator core throughput (scenario-cycles/s) at batch 1, 64, 256, 1024, and reset times; prints JSON.

    python benchmarks/bench_simulator.py [--seconds 3]
"""

from __future__ import annotations

import argparse
import json

from agents.bench import simulator_report

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per case (s)")
    print(json.dumps(simulator_report(ap.parse_args().seconds), indent=2))
