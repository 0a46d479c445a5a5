"""A run directory that holds one run's files and nothing else, and says how the run ended.

Reruns are the common case (`runs/<name>/` is reused every time), so a new run
*replaces* an earlier run's directory: a designer who reruns wants the latest
result there, not a mix. What it replaces it first recognises as a run
directory (it holds the `.microrobot-run` marker); a non-empty directory without
the marker is refused, so a mistyped `--out` never deletes a user's files.

While a run writes, it holds an exclusive lock on the marker; a second run into
the same directory is refused (exit 2) instead of interleaving its files.

metrics.json is written at the start with status "running" and padded to a
reserve, then rewritten in place at the end, so that the final record still fits
when the disk has filled up during the run.
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
from pathlib import Path

MARKER = ".microrobot-run"
METRICS = "metrics.json"
METRICS_RESERVE_BYTES = 256 * 1024


class RunDirError(Exception):
    """The run directory cannot be used: the message says why, in one line (exit 2, nothing written)."""


def claim(path: Path, marker: str, what: str) -> int:
    """Check `path` (a directory, not a file on the way; empty or holding `marker`), create it and take
    an exclusive lock on its marker; returns the lock's file descriptor (closing it releases the lock).
    what: "run" or "sweep", for the messages. RunDirError (one line) when it cannot be used."""
    p = Path(path)
    try:
        for parent in [p, *p.parents]:
            if parent.exists() and not parent.is_dir():
                raise RunDirError(f"{p}: {parent} is a file, not a directory; choose another --out")
        if p.is_dir() and any(p.iterdir()) and not (p / marker).is_file():
            raise RunDirError(f"{p}: the directory is not empty and holds no earlier {what} (no {marker}); "
                              f"choose another --out or empty it")
    except OSError as exc:  # a name too long, a permission denied on the way
        raise RunDirError(f"{p}: cannot use it as the {what} directory ({exc.strerror})") from None
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd = os.open(p / marker, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise RunDirError(f"{p}: cannot create the {what} directory ({exc.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise RunDirError(f"{p}: another {what} is writing into this directory; wait for it to end or "
                              f"choose another --out") from None
        raise RunDirError(f"{p}: cannot lock the {what} directory ({exc.strerror})") from None
    return fd


class RunDir:
    """Claim `path` for one run: checked, locked, emptied of an earlier run, metrics.json reserved."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._lock_fd: int | None = claim(self.path, MARKER, "run")
        self._clear()

    def _clear(self) -> None:
        p, fd = self.path, self._lock_fd
        try:
            for entry in p.iterdir():  # the earlier run's files (we hold the lock: no run is writing them)
                if entry.name == MARKER:
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            self._reserve()
        except OSError as exc:
            self.release()
            raise RunDirError(f"{p}: cannot prepare the run directory ({exc.strerror})") from None

    def _reserve(self) -> None:
        text = json.dumps({"status": "running", "message": "the run has not ended (or was killed)"}, indent=2)
        with open(self.path / METRICS, "w") as f:
            f.write(text + "\n" + " " * (METRICS_RESERVE_BYTES - len(text) - 1))

    def write_metrics(self, text: str) -> None:
        """metrics.json, rewritten in place within its reserve (no new disk blocks needed)."""
        data = text.encode()
        fd = os.open(self.path / METRICS, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            os.lseek(fd, 0, os.SEEK_SET)
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.ftruncate(fd, len(data))
        finally:
            os.close(fd)

    def release(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing drops the flock
            self._lock_fd = None

    def __enter__(self) -> "RunDir":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
