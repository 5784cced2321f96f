"""Headless renderings: a space-time occupancy image with ramp queues, and a text summary."""

from __future__ import annotations

import numpy as np

from ramp_env.units import SECONDS_PER_HOUR

#: Occupancy (%) -> colour anchors: free flow green, capacity yellow, congestion red, jam dark red.
_ANCHORS_PCT = np.array([0.0, 8.0, 13.0, 25.0, 60.0])
_ANCHORS_RGB = np.array([[0, 110, 0], [60, 170, 40], [240, 220, 40], [220, 40, 20], [90, 0, 0]], float)
CELL_PX = 8
RAMP_PX = 16
GAP_PX = 6


def occupancy_colours(occupancy_pct: np.ndarray) -> np.ndarray:
    """RGB uint8 colours of occupancies (%), any shape -> shape + (3,)."""
    o = np.asarray(occupancy_pct, float)
    rgb = np.stack([np.interp(o, _ANCHORS_PCT, _ANCHORS_RGB[:, k]) for k in range(3)], axis=-1)
    return rgb.astype(np.uint8)


def space_time_image(cell_occupancy_pct: np.ndarray, queue_fraction: np.ndarray, n_cycles: int) -> np.ndarray:
    """Space-time diagram (time downwards, one row per cycle; space rightwards, upstream first)
    of the cycles run so far, beside one bar per ramp of its queue as a fraction of storage
    (grey to white, red above storage). Shape (n_cycles, W, 3), uint8; unrun cycles are black.
    """
    k, n_cells = cell_occupancy_pct.shape
    n_ramps = queue_fraction.shape[1]
    width = n_cells * CELL_PX + GAP_PX + n_ramps * RAMP_PX
    img = np.zeros((n_cycles, width, 3), np.uint8)
    if k:
        img[:k, : n_cells * CELL_PX] = np.repeat(occupancy_colours(cell_occupancy_pct), CELL_PX, axis=1)
        q = np.clip(queue_fraction, 0.0, None)
        shade = (80 + 175 * np.clip(q, 0.0, 1.0)).astype(np.uint8)
        bars = np.stack([shade, shade, shade], axis=-1)
        bars[q > 1.0] = (230, 30, 30)
        img[:k, n_cells * CELL_PX + GAP_PX :] = np.repeat(bars, RAMP_PX, axis=1)
    return img


def text_summary(time_h: float, segment_names, occupancy_pct, speed_kmh, ramp_names, queue_veh, storage_veh, green_s) -> str:
    """One screen of text: time of day, detector readings per segment, queues and greens per ramp."""
    secs = int(round(time_h * SECONDS_PER_HOUR))
    lines = [f"ramp-env  {secs // int(SECONDS_PER_HOUR):02d}:{secs // 60 % 60:02d}:{secs % 60:02d}", "segment  occ %   speed km/h"]
    lines += [f"{n:<7} {o:6.1f}  {v:8.1f}" for n, o, v in zip(segment_names, occupancy_pct, speed_kmh)]
    lines.append("ramp    queue veh / storage   green s")
    lines += [f"{n:<7} {q:7.1f} / {s:<7.0f}      {g:5.1f}" for n, q, s, g in zip(ramp_names, queue_veh, storage_veh, green_s)]
    return "\n".join(lines) + "\n"
