"""Regenerate ramp_env/data/synthetic_detectors.csv, the shipped SYNTHETIC detector samples.

The paper's detector data are confidential; these samples are drawn around the documented
ground-truth curves ``ramp_env.road.diagrams.SYNTHETIC_GROUND_TRUTH`` with a fixed seed, so the file
is reproducible:  python scripts/generate_synthetic_detectors.py (compares with the shipped file;
``--write`` writes it).
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

import numpy as np

from agents import files
from ramp_env.road.diagrams import SYNTHETIC_GROUND_TRUTH, synthetic_samples

SEED = 20211123
SAMPLES_PER_SEGMENT = 2000
OUT = Path(__file__).resolve().parents[1] / "ramp_env" / "data" / "synthetic_detectors.csv"


def render() -> str:
    """The CSV text of the samples (occupancy to 0.001 %, speed to 0.01 km/h)."""
    rng = np.random.default_rng(SEED)
    buffer = io.StringIO()
    w = csv.writer(buffer, lineterminator="\n")
    w.writerow(["segment", "occupancy_pct", "speed_kmh"])
    for name, curve in SYNTHETIC_GROUND_TRUTH.items():
        occ, speed = synthetic_samples(rng, curve, SAMPLES_PER_SEGMENT)
        for o, v in zip(occ, speed):
            w.writerow([name, f"{o:.3f}", f"{v:.2f}"])
    return buffer.getvalue()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"write {OUT.name} (default: compare with it)")
    text = render()
    if ap.parse_args().write:
        files.write_text(OUT, text)
        print(f"wrote {OUT} (synthetic, seed {SEED})")
        return 0
    same = OUT.read_text() == text
    print(f"{OUT.name} {'is' if same else 'differs from'} what seed {SEED} gives" + ("" if same else ": --write rewrites it"))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
