"""What the command groups share: the argument types, the options that several commands take (each
defined here once), and the readers of parsed options and callbacks of progress."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING, Any, Callable

from ramp_env.plants import PLANTS
from ramp_env.road.signals import SIGNAL

if TYPE_CHECKING:
    from agents.rollout import RunSpec

#: ``add_parser`` of the subcommands' action: a command group's ``add_*`` functions take it.
AddParser = Callable[..., argparse.ArgumentParser]
SCENARIO_HELP = "'nominal' (default), 'lane-drop' (an S2 incident 07:30-08:30), 'lane-drop-all' or a scenario TOML file"
NETWORK_HELP = "network TOML file (default: the paper's motorway)"


# ------------------------------------------------------------------ argument types (argparse names the option)
def _number(text: str, kind: type, what: str) -> Any:
    """``text`` as a ``kind``; ArgumentTypeError "expected ``what``" if it is none."""
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    v = _number(text, int, "a non-negative integer")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """An integer >= 1."""
    v = non_negative_int(text)
    if v == 0:
        raise argparse.ArgumentTypeError("expected an integer >= 1, got 0")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0."""
    v = _number(text, float, "a number > 0")
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def green_s(text: str) -> float:
    """A green time in s within the signal's range."""
    v = _number(text, float, "a green time in s")
    if not (math.isfinite(v) and SIGNAL.green_min_s <= v <= SIGNAL.green_max_s):
        raise argparse.ArgumentTypeError(f"a green must be in [{SIGNAL.green_min_s:g}, {SIGNAL.green_max_s:g}] s per "
                                         f"{SIGNAL.cycle_s:g} s cycle, got {text!r}")
    return v


def fraction(text: str) -> float:
    """A number in [0, 1)."""
    v = _number(text, float, "a fraction in [0, 1)")
    if not (0.0 <= v < 1.0):
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 1), got {text!r}")
    return v


# ------------------------------------------------------------------ shared options
def plant_option(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--plant`` (a name of :data:`ramp_env.plants.PLANTS`), with ``--model`` its old name."""
    p.add_argument("--plant", "--model", dest="plant", default=None, choices=tuple(PLANTS),
                   help=help or "the plant: ctm (Godunov LWR with stochastic breakdown, default) or metanet (second "
                                 "order); --model: its old name")


def network_option(p: argparse.ArgumentParser, help: str = NETWORK_HELP) -> None:
    """``--network``: a network TOML file."""
    p.add_argument("--network", default=None, help=help)


def scenario_option(p: argparse.ArgumentParser) -> None:
    """``--scenario``: one scenario name or file (default: the task's, or nominal)."""
    p.add_argument("--scenario", default=None, help=SCENARIO_HELP)


def task_option(p: argparse.ArgumentParser, several: bool = False) -> None:
    """``--task NAME`` (or ``--tasks a,b|all`` for a command that runs several): a suite task of
    :data:`ramp_env.suite.TASKS`, in place of the scenario, plant and network options."""
    from ramp_env.suite import TASKS

    names = ", ".join(TASKS)
    if several:
        p.add_argument("--tasks", default=None, help=f"comma-separated suite tasks or 'all' ({names}): each its env "
                       "options (scenario, plant, demand scale, ...), in place of the scenarios")
    else:
        p.add_argument("--task", default=None, help=f"a suite task ({names}): its env options (scenario, plant, "
                       "demand scale, ...); --scenario, --plant, --network may only repeat them")


def road_options(p: argparse.ArgumentParser) -> None:
    """``--network`` and ``--plant``."""
    network_option(p)
    plant_option(p)


def run_options(p: argparse.ArgumentParser) -> None:
    """What one run is on: ``--scenario``, ``--task``, ``--network`` and ``--plant`` (read by :func:`run_spec`)."""
    scenario_option(p)
    task_option(p)
    road_options(p)


def no_progress_option(p: argparse.ArgumentParser, what: str = "bar") -> None:
    """``--no-progress``: no progress ``what`` (bar or messages) on stderr."""
    p.add_argument("--no-progress", action="store_true", help=f"no progress {what}")


# ------------------------------------------------------------------ readers of parsed options
def plant_options(args: argparse.Namespace) -> dict[str, Any]:
    """Env options every command shares: the network file and the plant, if given."""
    out: dict[str, Any] = {"network": args.network} if getattr(args, "network", None) else {}
    if getattr(args, "plant", None):
        out["plant"] = args.plant
    return out


def run_spec(args: argparse.Namespace, name: str | None = None, **explicit: Any) -> RunSpec:
    """The run a command asks for (:meth:`agents.rollout.RunSpec.given`): the task ``name`` (default:
    ``--task``, if given) with ``--scenario``, ``--network``, ``--plant`` and ``explicit`` (None = not
    given) on top."""
    from agents.rollout import RunSpec

    given = {"scenario": getattr(args, "scenario", None), **plant_options(args), **explicit}
    return RunSpec.given(name if name is not None else getattr(args, "task", None), given)


def command_line(args: argparse.Namespace) -> str:
    """The command as it was typed (kept in what it writes)."""
    return " ".join(["ramp-env", *args.argv])


def messages(enabled: bool) -> Callable[[str], None] | None:
    """A ``progress(message)`` callback printing to stderr; None when not ``enabled``."""
    return (lambda msg: print(msg, file=sys.stderr)) if enabled else None


def progress_bar(desc: str, enabled: bool) -> Callable[[int, int], None] | None:
    """A ``progress(done, total)`` callback drawing a tqdm bar on stderr, opened at its first call and
    closed when ``done`` reaches ``total``; None when not ``enabled`` or without tqdm."""
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    bar = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, desc=desc, file=sys.stderr)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return progress
