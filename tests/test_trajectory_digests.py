"""Bit-for-bit regression: every simulator array, cycle by cycle, hashed over whole days
(``scripts/trajectory_digest.py``) against the digests stored in ``tests/fixtures/trajectory_digests.json``.

A refactor or an optimisation of the plants must leave them unchanged. Digests depend on the
machine (CPU, numpy, numba), so they are compared on the machine that stored them only; on any
machine each case's checksum (the sum of its float arrays) is compared within a relative 1e-9
(store that machine's digests with ``python scripts/trajectory_digest.py --write`` from a revision
known to be right, then compare).
"""

from __future__ import annotations

import json

import pytest

from conftest import load_script


@pytest.mark.slow
def test_bit_for_bit_regression_of_every_trajectory_digest():
    td = load_script("trajectory_digest")
    stored = json.loads(td.STORED.read_text())
    assert list(stored["digests"]) == list(stored["checksums"]) == [label for label, *_ in td.CASES]
    now = {label: td.digest(scenario, config, n) for label, scenario, config, n in td.CASES}
    moved = [label for label, (_, checksum) in now.items()
             if checksum != pytest.approx(stored["checksums"][label], rel=td.CHECKSUM_RTOL)]
    assert moved == [], f"trajectories changed (beyond {td.CHECKSUM_RTOL:g} of their checksum) in: {moved}"
    if stored["machine"] != td.machine():
        pytest.skip(f"digests stored on {stored['machine']}, this is {td.machine()}: the checksums agree within "
                    f"{td.CHECKSUM_RTOL:g}; bit for bit on that machine only")
    moved = [label for label, (digest, _) in now.items() if digest != stored["digests"][label]]
    assert moved == [], f"trajectories changed (bit for bit) in: {moved}"
