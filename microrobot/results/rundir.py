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

A run killed outright (SIGKILL, a power cut, the OOM killer) cannot rewrite it: its
metrics.json says "running" forever. The lock tells the two apart: a live run holds
it, a dead one cannot. `read_status` reads a run directory's status that way, and
reports such a run as "crashed", with the simulated time of the last row it wrote
(from timeseries.csv, else timeseries.parquet, else the progress note the run keeps
in its marker file after every block of rows) and when it wrote it.
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import time
from pathlib import Path

MARKER = ".microrobot-run"
METRICS = "metrics.json"
METRICS_RESERVE_BYTES = 256 * 1024
PROGRESS_BYTES = 128  # the marker's progress note, rewritten in place (pid, last row's t, when)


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


def lock_is_held(path: Path, marker: str) -> bool | None:
    """Whether a process holds the lock on `path/marker` (True), nobody does (False), or there is
    no marker to lock (None). A probe only: it takes and drops a shared lock at once."""
    try:
        fd = os.open(Path(path) / marker, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError as exc:
        return exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN)
    finally:
        os.close(fd)  # drops the probe's lock
    return False


def _last_row_time(path: Path) -> tuple[float | None, float | None, str]:
    """(simulated time of the last row written, when it was written (unix time), which file said)."""
    csv_path, parquet_path, marker = path / "timeseries.csv", path / "timeseries.parquet", path / MARKER
    try:
        with open(csv_path, "rb") as f:
            header = [h.strip('"') for h in f.readline().decode().strip().split(",")]
            f.seek(0, os.SEEK_END)
            end = f.tell()
            f.seek(max(0, end - 65536))
            lines = f.read().split(b"\n")[:-1]  # whole lines only: a cut last one is dropped
        if lines and len(lines[-1].split(b",")) == len(header) and "t" in header:
            value = lines[-1].split(b",")[header.index("t")]
            return float(value), csv_path.stat().st_mtime, csv_path.name
    except (OSError, ValueError, UnicodeDecodeError):
        pass
    try:
        import pyarrow.parquet as pq

        meta = pq.ParquetFile(parquet_path)
        if meta.metadata.num_rows:
            last = meta.read_row_group(meta.num_row_groups - 1, columns=["t"]).column("t")
            return float(last[len(last) - 1].as_py()), parquet_path.stat().st_mtime, parquet_path.name
    except Exception:  # no such file, or a file that never got its footer (the run was killed)
        pass
    try:
        fields = dict(line.split(None, 1) for line in marker.read_text().splitlines() if " " in line.strip())
        if "last_row_t" in fields:
            return (float(fields["last_row_t"]), float(fields.get("written", marker.stat().st_mtime)),
                    f"the progress note in {marker.name}")
    except (OSError, ValueError):
        pass
    return None, None, ""


def read_status(path: Path, locked_by_caller: bool = False) -> dict | None:
    """How the run in `path` ended, as read back: metrics.json's status ("ok", "failed",
    "interrupted", or "running" while its process holds the lock), or "crashed" where it says
    "running" and no process holds the lock. None if `path` holds no run's metrics.json.

    Returns {"status", "message", "last_row_t_s", "last_written"} (the last two: crashed or running
    only; last_written: UTC, ISO 8601). locked_by_caller: the caller holds the lock itself (a run
    claiming the directory), so a "running" there is a crashed run."""
    path = Path(path)
    try:
        status = json.loads((path / METRICS).read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        return None
    out = {"status": status, "message": "", "last_row_t_s": None, "last_written": None}
    if status != "running":
        return out
    t, when, source = _last_row_time(path)
    out["last_row_t_s"] = t
    out["last_written"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(when)) if when is not None else None
    rows = (f"last row written at t = {t:.6g} s ({source}), {out['last_written']}" if t is not None
            else "no row written")
    if not locked_by_caller and lock_is_held(path, MARKER):
        out["message"] = f"is still running ({rows})"
    else:
        out["status"] = "crashed"
        out["message"] = (f"crashed: metrics.json says \"running\" but no process holds the run's lock (it was "
                          f"killed or the machine stopped); {rows}")
    return out


class RunDir:
    """Claim `path` for one run: checked, locked, emptied of an earlier run, metrics.json reserved.

    replaced: the earlier run's read_status when it had crashed (the CLI says so), else None."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._lock_fd: int | None = claim(self.path, MARKER, "run")
        earlier = read_status(self.path, locked_by_caller=True)  # an earlier "running" is a crashed run
        self.replaced = earlier if earlier is not None and earlier["status"] == "crashed" else None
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
            os.write(fd, f"pid {os.getpid()}\n".encode())
            self._reserve()
        except OSError as exc:
            self.release()
            raise RunDirError(f"{p}: cannot prepare the run directory ({exc.strerror})") from None

    def _reserve(self) -> None:
        text = json.dumps({"status": "running", "message": "the run has not ended (or was killed)"}, indent=2)
        with open(self.path / METRICS, "w") as f:
            f.write(text + "\n" + " " * (METRICS_RESERVE_BYTES - len(text) - 1))

    def note_progress(self, last_row_t: float) -> None:
        """Keep the simulated time of the last row written in the marker (what a crashed run's
        read_status reports when its Parquet file, never finished, cannot be read)."""
        if self._lock_fd is None:
            return
        text = f"pid {os.getpid()}\nlast_row_t {last_row_t!r}\nwritten {time.time()!r}\n".ljust(PROGRESS_BYTES)
        try:
            os.pwrite(self._lock_fd, text.encode()[:PROGRESS_BYTES], 0)
        except OSError:  # a full disk: the note is a convenience, the rows are what count
            pass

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
