"""Motorway network: segments split into cells, on-ramps, off-ramps, detectors; TOML loading.

TOML schema (all keys except the marked ones are optional)::

    cell_length_km = 0.5      # target cell length (km); 0 = one cell per segment (the paper)
    detector = "entry"        # what a segment's detector reports: "entry" (the cells whose
                              # centre lies within detector_span_km of the segment's upstream
                              # end, at least the first: just downstream of a merge) or
                              # "mean" (length-weighted average of all its cells)
    detector_span_km = 0.5

    [[segments]]              # upstream to downstream; required
    name = "S1"               # required, unique
    length_km = 4.7           # required, > 0
    lanes = 3                 # required, integer >= 1
    diagram = "synthetic:S1"  # or {law = "may", ...}, {csv = "f.csv"}, {pems = "f.txt"}
    metanet = {v_free_kmh = 102, critical_density_vehpkmpl = 33.5, a = 1.867}  # optional:
                              # METANET's curve for plant="metanet" (default: fitted to the diagram)

    [[onramps]]               # merge at the upstream end of `segment`
    name = "R1"               # required, unique
    segment = "S1"            # required, a segment name
    lanes = 1
    storage_veh = 200         # or storage_m (m of queue per lane * lanes / 5.5 m)
    saturation_flow_vehph_per_lane = 1800

    [[offramps]]              # diverge at the downstream end of `segment`
    name = "X1"
    segment = "S3"
    split = 0.1               # fraction of the segment's outflow that leaves, [0, 1)

    [vsl]                     # variable speed limits (used with the env option vsl=True)
    limits_kmh = [60, 120]    # required: the lowest and highest limit a gantry may show (km/h)
    step_kmh = 10             # 0: continuous; else the limits low, low + step, ..., high
    alpha = 0.1               # non-compliance: drivers' desired speed is (1 + alpha) x the limit
    max_change_kmh = 0        # largest change of a gantry's limit from one cycle to the next (0: none)
    [[vsl.gantries]]          # one controlled limit each; required: at least one
    name = "G1"               # required, unique
    segment = "S1"            # required, a segment name
    start_km = 3.2            # the stretch it covers, from the segment's upstream end (km;
    end_km = 4.7              # default: the whole segment): the cells whose centre lies in it
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ramp_env.road.diagrams import Diagram, MetanetSegment, diagram_from_spec
from ramp_env.options import check_options, option
from ramp_env.road.signals import SIGNAL
from ramp_env.units import M_PER_KM, SECONDS_PER_HOUR, VEHICLE_LENGTH_KM

DETECTORS = ("entry", "mean")


@dataclass(frozen=True)
class Segment:
    """A motorway segment: ``length_km`` (km), ``lanes``, its speed-occupancy diagram, and
    optionally its METANET fundamental diagram (else fitted to ``diagram``, see :mod:`ramp_env.plants.metanet`)."""

    name: str
    length_km: float
    lanes: int
    diagram: Diagram
    metanet: MetanetSegment | None = None

    @property
    def capacity_vehph(self) -> float:
        """Free-flow capacity of the whole cross-section (veh/h)."""
        return self.lanes * self.diagram.capacity_vehph_per_lane


@dataclass(frozen=True)
class OnRamp:
    """A metered on-ramp merging at the upstream end of ``segment``.

    ``storage_veh``: vehicles the ramp holds before the queue spills onto the urban network;
    ``saturation_flow_vehph_per_lane``: discharge rate per lane during green (veh/h).
    """

    name: str
    segment: str
    lanes: int = 1
    storage_veh: float = 200.0
    saturation_flow_vehph_per_lane: float = SIGNAL.saturation_flow_vehph_per_lane

    @property
    def saturation_flow_vehph(self) -> float:
        return self.lanes * self.saturation_flow_vehph_per_lane

    def queue_length_m(self, queue_veh):
        """Queue length (m) of ``queue_veh`` vehicles spread over the ramp's lanes."""
        return np.asarray(queue_veh) * VEHICLE_LENGTH_KM * M_PER_KM / self.lanes


@dataclass(frozen=True)
class OffRamp:
    """An off-ramp at the downstream end of ``segment`` taking ``split`` of its outflow."""

    name: str
    segment: str
    split: float


@dataclass(frozen=True)
class Gantry:
    """A variable-speed-limit gantry: its limit holds on the cells of ``segment`` whose centre lies
    in [``start_km``, ``end_km``) from the segment's upstream end (None: the segment's end)."""

    name: str
    segment: str
    start_km: float = 0.0
    end_km: float | None = None


@dataclass(frozen=True)
class SpeedLimits:
    """The network's variable speed limits: ``gantries``; the limits a gantry may show,
    [``low_kmh``, ``high_kmh``] in steps of ``step_kmh`` (0: continuous); the non-compliance factor
    ``alpha`` (Hegyi, De Schutter & Hellendoorn 2005: drivers' desired speed is (1 + alpha) x the
    shown limit; 0.1 there); ``max_change_kmh``, the largest change of one gantry's limit from one
    cycle to the next (0: none). See :mod:`ramp_env.plants` for the plants' use of the limit."""

    gantries: tuple[Gantry, ...]
    low_kmh: float
    high_kmh: float
    step_kmh: float = 0.0
    alpha: float = 0.1
    max_change_kmh: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "gantries", tuple(self.gantries))
        if not self.gantries:
            raise ValueError("vsl.gantries: give at least one gantry")
        _unique("vsl.gantries", [g.name for g in self.gantries])
        _in_range("vsl.limits_kmh[0]", self.low_kmh, 5.0, 200.0)
        _in_range("vsl.limits_kmh[1]", self.high_kmh, self.low_kmh + 1e-9, 200.0)
        _in_range("vsl.step_kmh", self.step_kmh, 0.0, self.high_kmh - self.low_kmh)
        if self.step_kmh > 0:
            n = (self.high_kmh - self.low_kmh) / self.step_kmh
            if abs(n - round(n)) > 1e-9:
                raise ValueError(f"vsl.step_kmh must divide limits_kmh = [{self.low_kmh}, {self.high_kmh}] into whole steps, "
                                 f"got {self.step_kmh}")
        _in_range("vsl.alpha", self.alpha, 0.0, 0.5)
        _in_range("vsl.max_change_kmh", self.max_change_kmh, 0.0, self.high_kmh - self.low_kmh)

    @property
    def levels_kmh(self) -> np.ndarray:
        """The limits a gantry may show (km/h), for a stepped range (ValueError if continuous)."""
        if self.step_kmh == 0:
            raise ValueError("vsl: continuous limits have no levels (step_kmh = 0)")
        n = int(round((self.high_kmh - self.low_kmh) / self.step_kmh))
        return self.low_kmh + self.step_kmh * np.arange(n + 1)

    def admissible(self, asked_kmh: np.ndarray, previous_kmh: np.ndarray) -> np.ndarray:
        """The limits shown (km/h) for ``asked_kmh`` (finite, (..., gantries)) after ``previous_kmh``:
        clipped to the range, rounded to the nearest step, then moved at most ``max_change_kmh`` from
        the previous limits (which lie on the range and steps themselves)."""
        v = np.clip(np.asarray(asked_kmh, dtype=float), self.low_kmh, self.high_kmh)
        if self.step_kmh > 0:
            v = self.low_kmh + np.round((v - self.low_kmh) / self.step_kmh) * self.step_kmh
        if self.max_change_kmh > 0:
            m = self.max_change_kmh
            if self.step_kmh > 0:  # stay on the steps
                m = np.floor(m / self.step_kmh + 1e-9) * self.step_kmh
            v = np.clip(v, previous_kmh - m, previous_kmh + m)
        return v


@dataclass(frozen=True)
class Network:
    """Segments (upstream to downstream), ramps, cell discretisation and detector placement."""

    segments: tuple[Segment, ...]
    onramps: tuple[OnRamp, ...] = ()
    offramps: tuple[OffRamp, ...] = ()
    cell_length_km: float = option(0.5, doc="target cell length of the discretisation (0: one cell per segment)",
                                   unit="km", low=0.0)
    detector: str = "entry"
    detector_span_km: float = 0.5
    vsl: SpeedLimits | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", tuple(self.segments))
        object.__setattr__(self, "onramps", tuple(self.onramps))
        object.__setattr__(self, "offramps", tuple(self.offramps))
        self._validate()

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        if not self.segments:
            raise ValueError("segments: a network needs at least one segment")
        _unique("segments", [s.name for s in self.segments])
        _unique("onramps", [r.name for r in self.onramps])
        _unique("offramps", [r.name for r in self.offramps])
        for i, s in enumerate(self.segments):
            _finite_positive(f"segments[{i}].length_km", s.length_km)
            if not (isinstance(s.lanes, (int, np.integer)) and s.lanes >= 1):
                raise ValueError(f"segments[{i}].lanes must be an integer >= 1, got {s.lanes!r}")
        names = self.segment_names
        for i, r in enumerate(self.onramps):
            _known(f"onramps[{i}].segment", r.segment, names)
            if not (isinstance(r.lanes, (int, np.integer)) and 1 <= r.lanes <= 4):
                raise ValueError(f"onramps[{i}].lanes must be an integer in [1, 4], got {r.lanes!r}")
            _in_range(f"onramps[{i}].storage_veh", r.storage_veh, 1.0, 5000.0)
            _in_range(f"onramps[{i}].saturation_flow_vehph_per_lane", r.saturation_flow_vehph_per_lane, 500.0, 2500.0)
        if len({r.segment for r in self.onramps}) != len(self.onramps):
            raise ValueError("onramps: at most one on-ramp may merge into each segment")
        for i, r in enumerate(self.offramps):
            _known(f"offramps[{i}].segment", r.segment, names)
            if not (0.0 <= r.split < 1.0):
                raise ValueError(f"offramps[{i}].split must be in [0, 1), got {r.split!r}")
            if r.segment == names[-1]:
                raise ValueError(f"offramps[{i}].segment: the last segment ends the network; use an earlier one")
        check_options(self)
        _known("detector", self.detector, DETECTORS)
        _finite_positive("detector_span_km", self.detector_span_km)
        if self.vsl is not None:
            for i, g in enumerate(self.vsl.gantries):
                where = f"vsl.gantries[{i}]"
                _known(f"{where}.segment", g.segment, names)
                length = self.segments[names.index(g.segment)].length_km
                _in_range(f"{where}.start_km", g.start_km, 0.0, length)
                if g.end_km is not None:
                    _in_range(f"{where}.end_km", g.end_km, g.start_km + 1e-9, length)

    # ------------------------------------------------------------------ names and lookups
    @property
    def segment_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.segments)

    @property
    def ramp_names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.onramps)

    def segment_index(self, name: str) -> int:
        _known("segment", name, self.segment_names)
        return self.segment_names.index(name)

    @property
    def ramp_segment_index(self) -> np.ndarray:
        """Index of the segment each on-ramp merges into (the controllers' measurement segment)."""
        return np.array([self.segment_index(r.segment) for r in self.onramps], dtype=np.int64)

    @property
    def storage_veh(self) -> np.ndarray:
        return np.array([r.storage_veh for r in self.onramps], dtype=float)

    @property
    def ramp_lanes(self) -> np.ndarray:
        return np.array([r.lanes for r in self.onramps], dtype=float)

    @property
    def diagrams(self) -> tuple[Diagram, ...]:
        return tuple(s.diagram for s in self.segments)

    # ------------------------------------------------------------------ cells
    @cached_property
    def cells_per_segment(self) -> np.ndarray:
        """round(L / cell_length_km) cells per segment (at least 1), or 1 when cell_length_km = 0."""
        if self.cell_length_km == 0:
            return np.ones(len(self.segments), dtype=np.int64)
        return np.array([max(1, round(s.length_km / self.cell_length_km)) for s in self.segments], dtype=np.int64)

    @cached_property
    def cell_segment(self) -> np.ndarray:
        """Segment index of each cell (upstream to downstream)."""
        return np.repeat(np.arange(len(self.segments)), self.cells_per_segment)

    @cached_property
    def cell_length_km_array(self) -> np.ndarray:
        lengths = np.array([s.length_km for s in self.segments])
        return (lengths / self.cells_per_segment)[self.cell_segment]

    @cached_property
    def cell_lanes(self) -> np.ndarray:
        return np.array([s.lanes for s in self.segments], dtype=float)[self.cell_segment]

    @property
    def n_cells(self) -> int:
        return int(self.cells_per_segment.sum())

    @cached_property
    def first_cell(self) -> np.ndarray:
        """Index of each segment's most upstream cell."""
        return np.concatenate([[0], np.cumsum(self.cells_per_segment)[:-1]]).astype(np.int64)

    @cached_property
    def ramp_interface(self) -> np.ndarray:
        """For each interface i (0 = origin -> cell 0, ..., n_cells = last cell -> exit): on-ramp index or -1."""
        out = np.full(self.n_cells + 1, -1, dtype=np.int64)
        for j, seg in enumerate(self.ramp_segment_index):
            out[self.first_cell[seg]] = j
        return out

    @cached_property
    def offramp_split(self) -> np.ndarray:
        """For each interface, the fraction of the upstream cell's outflow that exits there."""
        out = np.zeros(self.n_cells + 1)
        for r in self.offramps:
            seg = self.segment_index(r.segment)
            out[self.first_cell[seg] + self.cells_per_segment[seg]] = r.split
        return out

    @cached_property
    def detector_weights(self) -> np.ndarray:
        """Weight of each cell in its segment's detector reading (sums to 1 per segment)."""
        w = np.zeros(self.n_cells)
        for g in range(len(self.segments)):
            cells = np.flatnonzero(self.cell_segment == g)
            lengths = self.cell_length_km_array[cells]
            if self.detector == "entry":
                mid = np.cumsum(lengths) - lengths / 2.0
                lengths = np.where((mid < self.detector_span_km) | (np.arange(cells.size) == 0), lengths, 0.0)
            w[cells] = lengths / lengths.sum()
        return w

    def max_stable_dt_s(self) -> float:
        """Largest internal time step (s) meeting CFL: dt <= cell length / fastest wave speed."""
        waves = np.array([d.max_wave_speed_kmh for d in self.diagrams])[self.cell_segment]
        return float(np.min(self.cell_length_km_array / waves) * SECONDS_PER_HOUR)

    @cached_property
    def gantry_cells(self) -> tuple[np.ndarray, ...]:
        """The cells under each gantry (:class:`SpeedLimits`); ValueError for a gantry over no cell."""
        if self.vsl is None:
            return ()
        out = []
        lengths = self.cell_length_km_array
        for i, g in enumerate(self.vsl.gantries):
            seg = self.segment_index(g.segment)
            cells = self.first_cell[seg] + np.arange(self.cells_per_segment[seg])
            mid = np.cumsum(lengths[cells]) - lengths[cells] / 2.0
            end = self.segments[seg].length_km if g.end_km is None else g.end_km
            inside = cells[(mid >= g.start_km) & (mid < end)]
            if inside.size == 0:
                raise ValueError(f"vsl.gantries[{i}] ({g.name}): no cell centre lies in [{g.start_km}, {end}) km of "
                                 f"{g.segment} at {self.cell_length_km} km cells")
            out.append(inside.astype(np.int64))
        cover = np.concatenate(out)
        if np.unique(cover).size != cover.size:
            raise ValueError("vsl.gantries: two gantries cover the same cell")
        return tuple(out)

    # ------------------------------------------------------------------ construction
    def with_cells(self, cell_length_km: float) -> "Network":
        """The same network with another cell discretisation (0 = one cell per segment)."""
        return Network(self.segments, self.onramps, self.offramps, cell_length_km, self.detector, self.detector_span_km,
                       self.vsl)


def _unique(field_name: str, names: Sequence[str]) -> None:
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{field_name}: duplicate names {dup}")


def _known(field_name: str, value: Any, valid: Sequence) -> None:
    if value not in valid:
        raise ValueError(f"{field_name}: unknown value {value!r}; valid: {list(valid)}")


def _finite_positive(field_name: str, value: Any) -> None:
    if not (isinstance(value, (int, float, np.number)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{field_name} must be a finite number > 0, got {value!r}")


def _in_range(field_name: str, value: Any, low: float, high: float) -> None:
    if not (isinstance(value, (int, float, np.number)) and low <= value <= high):
        raise ValueError(f"{field_name} must be in [{low}, {high}], got {value!r}")


_SEGMENT_KEYS = {"name", "length_km", "lanes", "diagram", "metanet"}
_ONRAMP_KEYS = {"name", "segment", "lanes", "storage_veh", "storage_m", "saturation_flow_vehph_per_lane"}
_OFFRAMP_KEYS = {"name", "segment", "split"}
_TOP_KEYS = {"cell_length_km", "detector", "detector_span_km", "segments", "onramps", "offramps", "vsl"}
_VSL_KEYS = {"limits_kmh", "step_kmh", "alpha", "max_change_kmh", "gantries"}
_GANTRY_KEYS = {"name", "segment", "start_km", "end_km"}


def network_from_dict(data: Mapping[str, Any], base_dir: Path | None = None) -> Network:
    """Build and validate a network from a parsed TOML document (see the module docstring)."""
    no_unknown_keys("network", data, _TOP_KEYS)
    segs = []
    for i, s in enumerate(data.get("segments", [])):
        no_unknown_keys(f"segments[{i}]", s, _SEGMENT_KEYS)
        for key in ("name", "length_km", "lanes"):
            if key not in s:
                raise ValueError(f"segments[{i}].{key} is required")
        diagram = diagram_from_spec(s.get("diagram", f"synthetic:{s['name']}"), base_dir, f"segments[{i}].diagram")
        fd = None
        if "metanet" in s:
            keys = {"v_free_kmh", "critical_density_vehpkmpl", "a"}
            no_unknown_keys(f"segments[{i}].metanet", s["metanet"], keys)
            if set(s["metanet"]) != keys:
                raise ValueError(f"segments[{i}].metanet needs {sorted(keys)}")
            fd = MetanetSegment(**s["metanet"])
        segs.append(Segment(s["name"], s["length_km"], s["lanes"], diagram, fd))
    ramps = []
    for i, r in enumerate(data.get("onramps", [])):
        no_unknown_keys(f"onramps[{i}]", r, _ONRAMP_KEYS)
        for key in ("name", "segment"):
            if key not in r:
                raise ValueError(f"onramps[{i}].{key} is required")
        kw = {k: v for k, v in r.items() if k != "storage_m"}
        if "storage_m" in r:
            if "storage_veh" in r:
                raise ValueError(f"onramps[{i}]: give storage_veh or storage_m, not both")
            _finite_positive(f"onramps[{i}].storage_m", r["storage_m"])
            kw["storage_veh"] = r["storage_m"] * r.get("lanes", 1) / (VEHICLE_LENGTH_KM * M_PER_KM)
        ramps.append(OnRamp(**kw))
    offs = []
    for i, r in enumerate(data.get("offramps", [])):
        no_unknown_keys(f"offramps[{i}]", r, _OFFRAMP_KEYS)
        if set(r) != _OFFRAMP_KEYS:
            raise ValueError(f"offramps[{i}] needs {sorted(_OFFRAMP_KEYS)}")
        offs.append(OffRamp(**r))
    kw = {k: data[k] for k in ("cell_length_km", "detector", "detector_span_km") if k in data}
    if "vsl" in data:
        kw["vsl"] = speed_limits_from_dict(data["vsl"])
    return Network(tuple(segs), tuple(ramps), tuple(offs), **kw)


def speed_limits_from_dict(v: Mapping[str, Any]) -> SpeedLimits:
    """The ``[vsl]`` table of a network TOML (module docstring), validated field by field."""
    no_unknown_keys("vsl", v, _VSL_KEYS)
    for key in ("limits_kmh", "gantries"):
        if key not in v:
            raise ValueError(f"vsl.{key} is required")
    lim = v["limits_kmh"]
    if not (isinstance(lim, (list, tuple)) and len(lim) == 2):
        raise ValueError(f"vsl.limits_kmh must be [low, high] (km/h), got {lim!r}")
    gantries = []
    for i, g in enumerate(v["gantries"]):
        no_unknown_keys(f"vsl.gantries[{i}]", g, _GANTRY_KEYS)
        for key in ("name", "segment"):
            if key not in g:
                raise ValueError(f"vsl.gantries[{i}].{key} is required")
        gantries.append(Gantry(**g))
    return SpeedLimits(tuple(gantries), lim[0], lim[1], v.get("step_kmh", 0.0), v.get("alpha", 0.1), v.get("max_change_kmh", 0.0))


def finite_number(x: Any) -> bool:
    """Whether ``x`` is a finite int or float (numpy's included; a bool is not a number here)."""
    return isinstance(x, (int, float, np.number)) and not isinstance(x, bool) and math.isfinite(x)


class TimeWindow:
    """A span of the day from ``start_h`` to ``end_h`` (h of day), for the records that have them
    (an incident, a rain spell): its duration and the cycles it covers."""

    start_h: float
    end_h: float

    @property
    def duration_min(self) -> float:
        """Its duration (min)."""
        return (self.end_h - self.start_h) * 60.0

    def active(self, t_h: np.ndarray) -> np.ndarray:
        """Where it is on at times ``t_h`` (h of day; the start of each cycle)."""
        t = np.asarray(t_h, dtype=float)
        return (t >= self.start_h - 1e-9) & (t < self.end_h - 1e-9)


def model_from_table(cls: type, where: str, data: Mapping, tables: tuple[str, ...] = (), pairs: tuple[str, ...] = ()):
    """The dataclass ``cls`` from a parsed TOML table ``data`` (``where`` names it in errors):
    unknown keys refused, the keys ``tables`` as dicts and ``pairs`` as tuples."""
    no_unknown_keys(where, data, set(cls.__dataclass_fields__))
    data = dict(data)
    for key in tables:
        if key in data:
            data[key] = dict(data[key])
    for key in pairs:
        if key in data:
            data[key] = tuple(data[key])
    return cls(**data)


def no_unknown_keys(where: str, table: Mapping, allowed: set[str]) -> None:
    """ValueError naming ``where`` and its unknown keys (the valid ones listed) if ``table`` has keys outside ``allowed``."""
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(allowed)}")


def load_network(path: str | Path) -> Network:
    """Load a network TOML file (relative data paths are taken from its folder)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"network file not found: {path}")
    with open(path, "rb") as fh:
        return network_from_dict(tomllib.load(fh), base_dir=path.parent)


def paper_network(cell_length_km: float = 0.5) -> Network:
    """The paper's 7-segment motorway with 3 on-ramps, on the shipped synthetic diagrams."""
    text = resources.files("ramp_env.data").joinpath("paper_network.toml").read_text()
    return network_from_dict(tomllib.loads(text)).with_cells(cell_length_km)
