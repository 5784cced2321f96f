"""Safe writes of data files: atomic replacement and a lock against concurrent writers.

Every file a command stores (references, tuned parameters, submissions) is written to a temporary
file in the same folder and renamed over the old one (``os.replace``: a reader sees the old file
or the new one, never half of one), and a read-merge-write of a folder's data runs under
:func:`locked`, an exclusive ``flock`` on ``<folder>/.lock``, so two runs that add days to the same
file both keep theirs. A long run that keeps checkpoints in its output folder holds
:func:`sole_run` for its whole length, so a second run on the same folder stops at once instead of
removing the first one's checkpoints.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np


def write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (a temporary file beside it, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes(path, text.encode())


def write_json(path: Path, data: Any) -> Path:
    """Write ``data`` as indented JSON (a final newline) to ``path`` atomically."""
    return write_text(path, json.dumps(data, indent=1) + "\n")


def write_npz(path: Path, **arrays: np.ndarray) -> Path:
    """Write ``arrays`` as a compressed ``.npz`` to ``path`` atomically."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return write_bytes(path, buffer.getvalue())


@contextlib.contextmanager
def locked(directory: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``directory`` (``<directory>/.lock``) for the ``with`` block; a
    second writer waits for the first to finish."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / ".lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextlib.contextmanager
def sole_run(directory: Path, what: str) -> Iterator[None]:
    """Hold ``<directory>/.run.lock`` for a whole run of ``what`` (e.g. ``ramp-env references``);
    ValueError at once, nothing touched, where another run holds it (released when that run ends,
    however it ends: the lock is the open file's, not the file's existence)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    fh = open(directory / ".run.lock", "a")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        raise ValueError(f"{directory}: another {what} run is writing there (it holds {directory / '.run.lock'}); "
                         "wait for it to end, or give another --out") from None
    try:
        yield
    finally:
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


def resumed_by_name(names: Iterable[str], folder: Path, compute: Callable[[str], Any],
                    missing: bool = True) -> Iterator[tuple[str, Any]]:
    """A study that resumes by name: for each of ``names``, ``folder/<name>.json`` if it is there, else
    ``compute(name)`` written there atomically first (with ``missing`` False, a name without its file
    is skipped: nothing computed); yields (name, its data) in order, each as it is ready."""
    for name in names:
        path = Path(folder) / f"{name}.json"
        if not path.is_file():
            if not missing:
                continue
            write_json(path, compute(name))
        yield name, json.loads(path.read_text())
