"""Regenerate ramp_env/data/synthetic_detectors.csv, the shipped SYNTHETIC detector samples.

The paper's detector data are confidential; these samples are drawn around the documented
ground-truth curves ``ramp_env.diagrams.SYNTHETIC_GROUND_TRUTH`` with a fixed seed, so the file
is reproducible bit for bit:  python scripts/generate_synthetic_detectors.py
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ramp_env.diagrams import SYNTHETIC_GROUND_TRUTH, synthetic_samples

SEED = 20211123
SAMPLES_PER_SEGMENT = 2000
OUT = Path(__file__).resolve().parents[1] / "ramp_env" / "data" / "synthetic_detectors.csv"


def main() -> None:
    rng = np.random.default_rng(SEED)
    with open(OUT, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["segment", "occupancy_pct", "speed_kmh"])
        for name, curve in SYNTHETIC_GROUND_TRUTH.items():
            occ, speed = synthetic_samples(rng, curve, SAMPLES_PER_SEGMENT)
            for o, v in zip(occ, speed):
                w.writerow([name, f"{o:.3f}", f"{v:.2f}"])
    print(f"wrote {OUT} (synthetic, seed {SEED})")


if __name__ == "__main__":
    main()
