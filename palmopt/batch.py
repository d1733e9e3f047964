"""Plan a whole folder of parts, one JSON line per part, resumable, on a process pool or a dask cluster.

:func:`run_batch` plans every part file (``*.json`` with ``"format": "palmopt-part/1"``) of a folder
from an unknown start with :func:`palmopt.plan`, optionally verifies each plan in the simulator
(:func:`palmopt.sim.verify.verify`), and appends one result line per part to a JSON Lines file
(docs/batch.md describes a line). The design choices:

- **Whole lines only.** Only the calling process writes. Each line is one ``os.write`` of the
  encoded line and its newline on a file opened with ``O_APPEND``, then ``fsync``; the file is
  locked (``flock``) so that two batches cannot interleave. A crash or a kill can still cut the last
  line short; :func:`read_results` ignores such a torn tail, and the next run cuts it off before
  it appends, so the torn part is planned again.
- **Resumable.** A part whose file name, content hash (SHA-256 of the file's bytes) and settings
  match a line already in the file is not planned again. A changed file, or other settings, plans
  again (the old line stays; the newest matching line wins).
- **Results, not crashes.** A :class:`palmopt.NoPlanError` is the result ``"no plan"`` with its
  message; a bad part file (invalid JSON, a bad polygon) is the result ``"error"`` with its one-line
  error. An unexpected exception inside the planner (a bug, or a lost dask worker) is recorded as
  ``"crash"``, and crash lines are retried on the next run. JSON files that are not part files
  (a plan, a settings file) are skipped with a note.
- **The workers get the file's content,** not its path, so the part planned is exactly the one
  hashed, and a remote dask worker needs no access to the folder (only palmopt installed).

>>> settings = BatchSettings(mu_max=0.0, calibration_deg=1.0)
>>> settings.to_dict()
{'mu_max': 0.0, 'calibration_deg': 1.0, 'verify': False, 'trials': None, 'seed': None}
>>> classify_json(b'{"format": "palmopt-plan/1"}')
"not a part file (format 'palmopt-plan/1')"
>>> classify_json(b'{"format": "palmopt-part/1", "vertices": []}') is None
True
"""

from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from .errors import NoPlanError, PalmoptError
from .progress import progress

RESULT_FORMAT = "palmopt-batch-result/1"
PART_FORMAT_PREFIX = "palmopt-part/"
STATUSES = ("plan", "no plan", "error", "crash")
RETRIED_STATUSES = frozenset({"crash"})
MAX_PART_BYTES = 10_000_000
MAX_FAILURES_KEPT = 20
DASK_CONNECT_TIMEOUT_S = 15.0


class BatchError(PalmoptError, ValueError):
    """A batch request is not acceptable (missing folder, bad option, results file in use)."""


# -- settings and tasks ----------------------------------------------------------------------------

@dataclass(frozen=True)
class BatchSettings:
    """What a part is planned (and verified) with; part of the resume key.

    Parameters
    ----------
    mu_max : float, optional
        Friction bound for :func:`palmopt.plan`; None uses each part's own ``mu_max``.
    calibration_deg : float
        Palm calibration error the plan must tolerate, degrees.
    verify : bool
        Run the simulator on each plan found.
    trials, seed : int
        Monte Carlo trials and seed of the verification (ignored, and recorded as None, without
        ``verify``, so that they do not force a re-plan).

    Examples
    --------
    >>> BatchSettings(mu_max=3.0).validate()
    Traceback (most recent call last):
        ...
    palmopt.batch.BatchError: --mu-max must be a number in [0, 2], got 3.0
    """

    mu_max: float | None = None
    calibration_deg: float = 1.0
    verify: bool = False
    trials: int = 100
    seed: int = 0

    def validate(self) -> None:
        """Raise :class:`BatchError` (one line) for a value the planner or simulator would refuse."""
        mu = self.mu_max
        if mu is not None and (isinstance(mu, bool) or not isinstance(mu, (int, float)) or not math.isfinite(mu)
                               or not 0.0 <= mu <= 2.0):
            raise BatchError(f"--mu-max must be a number in [0, 2], got {mu!r}")
        c = self.calibration_deg
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) or not 0.0 <= c <= 10.0:
            raise BatchError(f"--calibration-deg must be in [0, 10] degrees, got {c!r}")
        if self.verify:
            if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
                raise BatchError(f"--trials must be a positive integer, got {self.trials!r}")
            if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
                raise BatchError(f"--seed must be a non-negative integer, got {self.seed!r}")

    def to_dict(self) -> dict[str, Any]:
        """The settings as recorded in a result line (JSON-ready, canonical)."""
        return {"mu_max": None if self.mu_max is None else float(self.mu_max),
                "calibration_deg": float(self.calibration_deg), "verify": bool(self.verify),
                "trials": int(self.trials) if self.verify else None, "seed": int(self.seed) if self.verify else None}


@dataclass(frozen=True)
class PartTask:
    """One part file to plan: its name in the folder, its bytes and their hash, the settings."""

    file: str
    data: bytes = field(repr=False)
    sha256: str
    settings: dict[str, Any]
    error: str | None = None  # set when the file could not be read at all (the result is "error")

    @property
    def key(self) -> tuple[str, str, str]:
        return result_key(self.file, self.sha256, self.settings)


def result_key(file: str, sha256: str, settings: dict[str, Any]) -> tuple[str, str, str]:
    """The resume key: file name in the folder, content hash, settings (canonical JSON)."""
    return (file, sha256, json.dumps(settings, sort_keys=True))


def classify_json(data: bytes) -> str | None:
    """None if ``data`` is to be planned as a part file, else why it is skipped.

    A file is planned when it is not valid JSON (its error becomes its result: it may be a broken
    part file) or when its ``format`` starts with ``palmopt-part/`` (an unknown version is an error
    result too). Valid JSON of any other kind is skipped.
    """
    try:
        value = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    if not isinstance(value, dict):
        return f"not a part file (a JSON {type(value).__name__}, not an object)"
    fmt = value.get("format")
    if isinstance(fmt, str) and fmt.startswith(PART_FORMAT_PREFIX):
        return None
    if fmt is None:
        return "not a part file (no 'format' field)"
    return f"not a part file (format {fmt!r})"


def scan_folder(folder: str | os.PathLike[str], settings: BatchSettings,
                exclude: str | os.PathLike[str] | None = None) -> tuple[list[PartTask], list[str]]:
    """The part files of ``folder`` (``*.json``, not recursive, sorted by name) and the skip notes;
    ``exclude`` (the results file, if it lies in the folder) is passed over silently.

    Examples
    --------
    >>> scan_folder("/nonexistent/catalog", BatchSettings())
    Traceback (most recent call last):
        ...
    palmopt.batch.BatchError: part folder '/nonexistent/catalog' does not exist
    """
    root = Path(folder)
    if not root.exists():
        raise BatchError(f"part folder '{root}' does not exist")
    if not root.is_dir():
        raise BatchError(f"'{root}' is not a folder (give the folder that holds the part files)")
    recorded = settings.to_dict()
    skip = Path(exclude).resolve() if exclude is not None else None
    tasks: list[PartTask] = []
    notes: list[str] = []
    for path in sorted(p for p in root.glob("*.json") if p.is_file()):
        name = path.name
        if skip is not None and path.resolve() == skip:
            continue
        try:
            size = path.stat().st_size
            if size > MAX_PART_BYTES:
                tasks.append(PartTask(name, b"", _sha256_file(path), recorded,
                                      error=f"part file '{name}' is {size} bytes; the limit is {MAX_PART_BYTES} bytes"))
                continue
            data = path.read_bytes()
        except OSError as exc:
            notes.append(f"{name}: skipped, cannot read it: {exc.strerror or exc}")
            continue
        reason = classify_json(data)
        if reason is not None:
            notes.append(f"{name}: skipped, {reason}")
            continue
        tasks.append(PartTask(name, data, hashlib.sha256(data).hexdigest(), recorded))
    return tasks, notes


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# -- one part (runs in a worker) -------------------------------------------------------------------

def _parse_part(task: PartTask) -> Any:
    from .part_io import part_from_dict
    from .errors import PartError

    if task.error is not None:
        raise PartError(task.error)
    if not task.data.strip():
        raise PartError(f"part file '{task.file}' is empty")
    try:
        text = task.data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PartError(f"part file '{task.file}' is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PartError(f"part file '{task.file}' is not valid JSON (truncated?): {exc.msg} at line {exc.lineno} "
                        f"column {exc.colno}") from None
    return part_from_dict(value, source=task.file)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _verification(plan_dict: dict[str, Any], trials: int, seed: int) -> dict[str, Any]:
    from .sim.verify import verify

    t0 = time.perf_counter()
    try:
        report = verify(plan_dict, trials, seed, workers=1)
    except PalmoptError as exc:
        return {"error": _one_line(exc), "seconds": round(time.perf_counter() - t0, 3)}
    failures = report.failures
    return {"trials": len(report.trials), "successes": report.successes, "success_rate": report.success_rate,
            "seed": report.seed, "expected_label": report.expected_label,
            "by_start": [{"group": t.group, "trials": t.trials, "successes": t.successes} for t in report.by_start],
            "by_mu": [{"group": t.group, "trials": t.trials, "successes": t.successes} for t in report.by_mu],
            "failures": [f.spec.to_dict() for f in failures[:MAX_FAILURES_KEPT]],
            "failures_left_off": max(0, len(failures) - MAX_FAILURES_KEPT),
            "seconds": round(time.perf_counter() - t0, 3)}


def plan_one(task: PartTask) -> dict[str, Any]:
    """Plan (and verify) one part; always returns its result line as a dict, never raises for a
    part's own problem. Top-level so that process pools and dask workers can run it.

    Examples
    --------
    >>> t = PartTask("broken.json", b'{"format": "palmopt-part/1", "vertices": [[0, 0]', "0" * 64,
    ...              BatchSettings().to_dict())
    >>> r = plan_one(t)
    >>> r["status"], r["reason"]
    ('error', "part file 'broken.json' is not valid JSON (truncated?): Expecting ',' delimiter at line 1 column 49")
    """
    from . import planner, __version__

    s = task.settings
    record: dict[str, Any] = {"format": RESULT_FORMAT, "file": task.file, "part": None, "sha256": task.sha256,
                              "settings": dict(s), "status": None, "goal": None, "waypoints": None, "plan": None,
                              "reason": None, "seconds": None, "verification": None, "palmopt_version": __version__}
    t0 = time.perf_counter()
    try:
        part = _parse_part(task)
        record["part"] = part.name
        p = planner.plan(part, mu_max=s["mu_max"], calibration_deg=s["calibration_deg"])
        plan_dict = json.loads(p.to_json())
    except NoPlanError as exc:
        record.update(status="no plan", reason=_one_line(exc))
    except PalmoptError as exc:
        record.update(status="error", reason=_one_line(exc))
    except Exception as exc:  # a bug in the planner must not cost the rest of the batch; retried on rerun
        record.update(status="crash", reason=f"{type(exc).__name__}: {_one_line(exc)}")
    else:
        record.update(status="plan", goal=p.goal, waypoints=[list(w) for w in p.waypoints], plan=plan_dict)
    record["seconds"] = round(time.perf_counter() - t0, 3)
    if record["status"] == "plan" and s.get("verify"):
        record["verification"] = _verification(record["plan"], int(s["trials"]), int(s["seed"]))
    record["finished_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return record


def crash_record(task: PartTask, exc: BaseException) -> dict[str, Any]:
    """The result line of a part whose worker failed outside :func:`plan_one` (e.g. a lost worker)."""
    from . import __version__

    return {"format": RESULT_FORMAT, "file": task.file, "part": None, "sha256": task.sha256,
            "settings": dict(task.settings), "status": "crash", "goal": None, "waypoints": None, "plan": None,
            "reason": f"{type(exc).__name__}: {_one_line(exc)}", "seconds": None, "verification": None,
            "palmopt_version": __version__,
            "finished_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}


# -- the results file ------------------------------------------------------------------------------

@dataclass
class ResultsRead:
    """What :func:`read_results` found: the whole lines, and what it ignored."""

    records: list[dict[str, Any]]
    torn_tail: bool = False          # the file ended in a line cut short (no newline, not JSON)
    bad_lines: list[int] = field(default_factory=list)  # 1-based numbers of whole lines that are not results


_REQUIRED = ("file", "sha256", "settings", "status")


def _is_record(value: Any) -> bool:
    return (isinstance(value, dict) and value.get("format") == RESULT_FORMAT and all(k in value for k in _REQUIRED)
            and isinstance(value["settings"], dict) and value["status"] in STATUSES)


def read_results(path: str | os.PathLike[str]) -> ResultsRead:
    """Read a results file; a missing file is empty. A torn last line and malformed lines are
    ignored (and reported), never fatal.

    Examples
    --------
    >>> read_results("/nonexistent/results.jsonl").records
    []
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        return ResultsRead([])
    except OSError as exc:
        raise BatchError(f"cannot read results file '{p}': {exc.strerror or exc}") from None
    out = ResultsRead([])
    lines = raw.split(b"\n")
    tail = lines.pop()  # after the last newline: b"" for a whole file
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        value = _decode(line)
        if _is_record(value):
            out.records.append(value)
        else:
            out.bad_lines.append(number)
    if tail.strip():
        value = _decode(tail)
        if _is_record(value):  # a whole line missing only its newline (edited by hand): keep it
            out.records.append(value)
        else:
            out.torn_tail = True
    return out


def _decode(line: bytes) -> Any:
    try:
        return json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None


class ResultsWriter:
    """Appends whole result lines to a results file; holds an exclusive lock while open.

    On opening, a torn tail left by a killed run is cut off (or, if it is a whole line missing its
    newline, completed), so that the next line starts on a line of its own.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._fd: int | None = None
        self._start = 0
        self.written = 0

    def __enter__(self) -> ResultsWriter:
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as exc:
            raise BatchError(f"cannot open results file '{self.path}': {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise BatchError(f"results file '{self.path}' is in use by another palmopt batch") from None
            raise BatchError(f"cannot lock results file '{self.path}': {exc.strerror or exc}") from None
        self._fd = fd
        try:
            self._repair_tail()
            self._start = os.fstat(fd).st_size  # this writer's lines follow here (the file is locked)
        except BaseException:
            self.close()
            raise
        return self

    def _repair_tail(self) -> None:
        assert self._fd is not None
        raw = self.path.read_bytes()
        if not raw or raw.endswith(b"\n"):
            return
        cut = raw.rfind(b"\n") + 1
        if _is_record(_decode(raw[cut:])):
            self._write_all(b"\n")
        else:
            os.ftruncate(self._fd, cut)
        os.fsync(self._fd)

    def _write_all(self, data: bytes) -> None:
        assert self._fd is not None
        view = memoryview(data)
        while view:  # one write for any line a regular file accepts whole; a short write is a torn line
            n = os.write(self._fd, view)
            view = view[n:]

    def append(self, record: dict[str, Any]) -> None:
        """Write ``record`` as one line (single write of line + newline, then fsync)."""
        if self._fd is None:
            raise BatchError(f"results file '{self.path}' is not open")
        line = json.dumps(record, separators=(",", ":"), allow_nan=False, default=_json_default) + "\n"
        self._write_all(line.encode("utf-8"))
        os.fsync(self._fd)
        self.written += 1

    def lines_on_disk(self) -> int:
        """The whole lines this writer has put in the file, counted in the file itself.

        Exact where :attr:`written` may lag: a Ctrl-C that lands after a line's write but before
        its bookkeeping (during the ``fsync``, say) leaves that line on disk and uncounted.
        """
        try:
            with self.path.open("rb") as f:
                f.seek(self._start)
                return f.read().count(b"\n")
        except OSError:
            return self.written

    def close(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# -- executing -------------------------------------------------------------------------------------

def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it terminates the pool


def _run_serial(tasks: list[PartTask]) -> Iterator[tuple[PartTask, dict[str, Any]]]:
    for task in tasks:
        yield task, plan_one(task)


def _run_pool(tasks: list[PartTask], workers: int) -> Iterator[tuple[PartTask, dict[str, Any]]]:
    import multiprocessing

    by_file = {t.file: t for t in tasks}
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(min(workers, len(tasks)), initializer=_ignore_sigint) as pool:  # __exit__ terminates
        for record in pool.imap_unordered(plan_one, tasks, chunksize=1):
            yield by_file[record["file"]], record


def _run_dask(tasks: list[PartTask], address: str) -> Iterator[tuple[PartTask, dict[str, Any]]]:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise BatchError("--scheduler needs dask.distributed: pip install 'palmopt[cluster]'") from None
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except Exception as exc:  # a bad address (ValueError), refused or timed out (OSError): all one line
        # the half-built Client closes itself when collected; collect it now, not later inside another
        # cluster's start-up, where its close deadlocks (seen in the test suite)
        import gc

        gc.collect()
        raise BatchError(f"cannot reach the dask scheduler at {address!r}: {_one_line(exc)}") from None
    try:
        futures = client.map(plan_one, tasks, pure=False)
        task_of = {f.key: t for f, t in zip(futures, tasks)}
        for future in as_completed(futures):
            task = task_of[future.key]
            try:
                record = future.result()
            except Exception as exc:  # a lost worker, palmopt missing on the worker: retried on rerun
                record = crash_record(task, exc)
            yield task, record
    finally:
        try:
            client.cancel(futures)
        except Exception:
            pass
        client.close()


@dataclass
class BatchReport:
    """The outcome of :func:`run_batch`: one record per part file of the folder, in name order."""

    records: list[dict[str, Any]]
    new: int
    kept: int
    notes: list[str]

    def counts(self) -> dict[str, int]:
        out = {s: 0 for s in STATUSES}
        for r in self.records:
            out[r["status"]] += 1
        return out


def run_batch(folder: str | os.PathLike[str], out: str | os.PathLike[str], settings: BatchSettings | None = None,
              *, workers: int = 1, scheduler: str | None = None, progress_enabled: bool | None = None,
              note: Callable[[str], None] | None = None) -> BatchReport:
    """Plan every part file of ``folder``, appending one result line per part to ``out``.

    Parameters
    ----------
    folder
        The folder of part files (``*.json``; other JSON files are skipped with a note).
    out
        The results file (JSON Lines); parts already there with the same content and settings are
        not planned again.
    settings
        Planning and verification settings (default: :class:`BatchSettings`).
    workers
        Local processes (1: plan in this process).
    scheduler
        Address of a dask.distributed scheduler; the parts are planned on its cluster instead.
    progress_enabled
        Force the progress bar on or off (default: on an interactive terminal only).
    note
        Receives the one-line notes (skipped files, ignored lines); default: printed to stderr.

    Raises
    ------
    BatchError
        A missing folder, a bad setting, a results file in use or not writable.
    KeyboardInterrupt
        On Ctrl-C, after every finished line is written (a rerun resumes).

    Examples
    --------
    Planning takes seconds per part, so this is not a doctest (tests/test_batch.py runs it)::

        report = run_batch("examples/parts", "results.jsonl", BatchSettings(mu_max=0.0), workers=2)
        print(summary_table(report))
    """
    settings = settings or BatchSettings()
    settings.validate()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise BatchError(f"--workers must be a positive integer, got {workers!r}")
    if scheduler is not None and workers != 1:
        raise BatchError(f"use --workers or --scheduler, not both (got --workers {workers} and --scheduler {scheduler!r})")
    out_path = Path(out)
    if out_path.is_dir():
        raise BatchError(f"--out '{out_path}' is a folder; give the results file (e.g. results.jsonl)")
    if not out_path.parent.is_dir():
        raise BatchError(f"the folder of --out '{out_path}' does not exist")
    say = note or (lambda text: print(f"palmopt batch: {text}", file=sys.stderr, flush=True))

    tasks, notes = scan_folder(folder, settings, exclude=out_path)
    for text in notes:
        say(text)
    previous = read_results(out_path)
    if previous.torn_tail:
        say(f"{out_path.name}: the last line was cut short (an interrupted run); it is ignored and redone")
    if previous.bad_lines:
        say(f"{out_path.name}: ignored {len(previous.bad_lines)} line(s) that are not results "
            f"(line {', '.join(map(str, previous.bad_lines[:5]))}{', ...' if len(previous.bad_lines) > 5 else ''})")
    done: dict[tuple[str, str, str], dict[str, Any]] = {}
    for r in previous.records:  # the newest line of a key wins
        if r["status"] not in RETRIED_STATUSES:
            done[result_key(r["file"], r["sha256"], r["settings"])] = r
    found: dict[str, dict[str, Any]] = {t.file: done[t.key] for t in tasks if t.key in done}
    kept = len(found)
    todo = [t for t in tasks if t.key not in done]

    new = 0
    if todo:
        with ResultsWriter(out_path) as writer:
            runner = (_run_dask(todo, scheduler) if scheduler is not None
                      else _run_pool(todo, workers) if workers > 1 and len(todo) > 1 else _run_serial(todo))
            try:
                with progress(total=len(todo), desc="parts", unit="part", enabled=progress_enabled) as bar:
                    for task, record in runner:
                        writer.append(record)
                        found[task.file] = record
                        new += 1
                        bar.note(f"{task.file}: {record['status']}")
                        bar.update()
            except KeyboardInterrupt:
                runner.close()  # terminate the pool or cancel the cluster's futures now
                done_now = writer.lines_on_disk()  # also a line whose write the interrupt cut from its count
                say(f"interrupted: {done_now} new result line(s) written to {out_path}, "
                    f"{len(todo) - done_now} part(s) left; run the same command again to resume")
                raise
            finally:
                runner.close()
    elif not tasks:
        say(f"no part files in '{folder}'")
    records = [found[t.file] for t in tasks if t.file in found]
    return BatchReport(records, new, kept, notes)


# -- the summary -----------------------------------------------------------------------------------

def _sim_cell(record: dict[str, Any]) -> str:
    v = record.get("verification")
    if not v:
        return "-"
    if "error" in v:
        return "error"
    return f"{v['successes']}/{v['trials']} ({100.0 * v['success_rate']:.0f}%)"


def summary_table(report: BatchReport) -> str:
    """The end-of-batch table (part, file, status, goal, number of waypoints, planning seconds,
    simulator success) and a line of totals, new and kept.

    Examples
    --------
    >>> rec = {"file": "a.json", "part": "a", "status": "no plan", "goal": None, "waypoints": None,
    ...        "seconds": 1.5, "verification": None}
    >>> print(summary_table(BatchReport([rec], new=1, kept=0, notes=[])))
    part  file    status   goal  waypoints  seconds  sim
    a     a.json  no plan  -             -      1.5  -
    1 part(s): 0 plan, 1 no plan, 0 error; 1 planned now, 0 kept from earlier runs
    """
    rows = [("part", "file", "status", "goal", "waypoints", "seconds", "sim")]
    for r in report.records:
        rows.append((r.get("part") or "-", r["file"], r["status"], r.get("goal") or "-",
                     str(len(r["waypoints"])) if r.get("waypoints") is not None else "-",
                     f"{r['seconds']:.1f}" if isinstance(r.get("seconds"), (int, float)) else "-", _sim_cell(r)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    right = {4, 5}
    lines = ["  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))).rstrip()
             for row in rows]
    c = report.counts()
    crash = f", {c['crash']} crash (retried on rerun)" if c["crash"] else ""
    lines.append(f"{len(report.records)} part(s): {c['plan']} plan, {c['no plan']} no plan, {c['error']} error{crash}; "
                 f"{report.new} planned now, {report.kept} kept from earlier runs")
    return "\n".join(lines)


__all__ = ["BatchError", "BatchReport", "BatchSettings", "PartTask", "ResultsRead", "ResultsWriter", "classify_json",
           "crash_record", "plan_one", "read_results", "result_key", "run_batch", "scan_folder", "summary_table"]

