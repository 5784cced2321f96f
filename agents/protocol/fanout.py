"""Independent jobs (a reference's days) run one after the other or as Ray tasks, each result handed
back as soon as it is done (so a run checkpoints job by job and a lost worker loses one job).

``address``: None runs the jobs here, serially; ``"local"`` starts a local Ray on this machine's
CPUs (``num_cpus`` of them); any other string joins that running cluster (``ray start --head``,
then ``--ray auto`` or ``--ray HOST:PORT``). Ray is the ``ray`` extra, imported only when used. A
job's result does not depend on where it runs: the jobs given here draw nothing from a shared
generator (each day's search streams come from its own seed). A local Ray's workers run at the
caller's niceness: Ray's default (15) left them a few percent of a shared machine's cores.
"""

from __future__ import annotations

import logging
import os
from typing import Any, Callable, Sequence

LOCAL = "local"


def run(job: Callable[..., Any], args: Sequence[tuple], done: Callable[[tuple, Any], None],
        address: str | None = None, num_cpus: int | None = None) -> list[Any]:
    """``job(*a)`` for every ``a`` in ``args``; ``done(a, result)`` is called as each finishes (in
    the order they finish on Ray); returns the results in the order of ``args``."""
    if address is None:
        results = []
        for a in args:
            results.append(job(*a))
            done(a, results[-1])
        return results
    try:
        import ray
    except ModuleNotFoundError as err:
        raise ValueError('--ray needs the optional package ray: pip install "ramp-env[ray]"') from err
    started = not ray.is_initialized()
    if started:
        quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
        if address == LOCAL:
            # Ray's raylet reads its config from RAY_<name> when it starts, and sets its workers' niceness
            before = os.environ.get("RAY_worker_niceness")
            os.environ["RAY_worker_niceness"] = before if before is not None else str(os.nice(0))
            try:
                ray.init(num_cpus=num_cpus, include_dashboard=False, **quiet)
            finally:
                if before is None:
                    del os.environ["RAY_worker_niceness"]
        else:
            ray.init(address=address, **quiet)
    try:
        remote = ray.remote(num_cpus=1)(job)
        refs = [remote.remote(*a) for a in args]
        which = {ref: a for ref, a in zip(refs, args)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                done(which[ref], ray.get(ref))
        return [ray.get(ref) for ref in refs]
    finally:
        if started:
            ray.shutdown()
