"""Output files and directories written whole or not at all, one writer per directory, and the
one reader of input files (:func:`read_input`, its errors one line each).

A run that fails or is interrupted must not leave a half-written file, nor a previous run's
``linkage.json`` beside its new ``report.json``; two runs into one directory must not mix their
files. Three tools do that:

* :func:`atomic_path` -- a temporary file next to the target, renamed over it (``os.replace``)
  only when writing succeeded; it keeps the target's suffix, so writers that choose the format
  from the name (matplotlib) write the right one.
* :func:`atomic_directory` -- a temporary directory next to the target, renamed into place only
  on success; a previous output directory is replaced as a whole. A directory holding anything
  but previous outputs is refused (so ``--out .`` cannot wipe a project).
* :func:`write_concurrently` -- several files written at once, each but the first by a forked
  child process (where forking is safe), so a figure and an animation take the time of the
  longer, not of both.
* :class:`Preforked` -- a writer process forked before a long computation, which imports the
  writers' modules (matplotlib) and draws once on another core meanwhile; :func:`write_concurrently` then hands
  it the writers, so the files take the time of drawing them, without the imports.
* :func:`reserve` -- an exclusive, non-blocking ``fcntl.flock`` on ``.NAME.lock`` beside the
  directory, held from before the search until the files are in place; a second run into the
  same directory gets :class:`~linkage_micp.errors.OutputBusyError` at once. The lock is
  re-entrant within one process. The lock file stays (removing it would race with a waiting
  run); it is empty and hidden.

Example::

    with reserve("result"):          # before the long computation: fail fast
        answer = compute()
        with atomic_directory("result") as tmp:
            (tmp / "report.json").write_text(answer)
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TypeVar

from .errors import LinkageMicpError, OptionsError, OutputBusyError

__all__ = ["RESULT_FILES", "is_result_entry", "check_directory", "reserve", "atomic_path", "atomic_directory",
           "write_concurrently", "Preforked", "read_input"]

T = TypeVar("T")

RESULT_FILES = frozenset({"report.json", "linkage.json", "figure.png", "animation.gif", "verification.json"})
"""Names :meth:`linkage_micp.synthesis.SynthesisResult.save` writes (also in ``1/``, ``2/``, ...)."""

_HELD: dict[Path, tuple[int, int]] = {}
"""Locks this process holds: directory -> (file descriptor, depth)."""


def is_result_entry(entry: Path) -> bool:
    """True for a file of :data:`RESULT_FILES` or a numbered folder holding only such files."""
    if entry.is_dir() and not entry.is_symlink():
        return entry.name.isdigit() and all(is_result_entry(e) for e in entry.iterdir())
    return entry.name in RESULT_FILES


def check_directory(path: str | Path, replaceable: Callable[[Path], bool] = is_result_entry) -> Path:
    """``path`` resolved, or an OptionsError when it cannot become an output directory: it is the
    current directory or holds it, it is a file, an ancestor is a file, the nearest existing
    ancestor is not writable, or it already holds entries ``replaceable`` does not accept."""
    path = Path(path).resolve()
    here = Path.cwd().resolve()
    if path == here or path in here.parents:   # replacing it would leave us (and the shell) in a deleted one
        raise OptionsError(f"output directory {str(path)!r} is the current directory or holds it; "
                           "give a subdirectory such as 'result'")
    if path.exists() and not path.is_dir():
        raise OptionsError(f"output directory {str(path)!r} is an existing file; give a directory path")
    if path.is_dir():
        foreign = sorted(e.name for e in path.iterdir() if not replaceable(e))
        if foreign:
            raise OptionsError(f"output directory {str(path)!r} holds files no run wrote ({', '.join(foreign[:3])}"
                               f"{', ...' if len(foreign) > 3 else ''}); give a new or empty directory")
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        raise OptionsError(f"cannot create output directory {str(path)!r}: {str(existing)!r} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OptionsError(f"cannot create output directory {str(path)!r}: {str(existing)!r} is not writable; "
                           "give a directory you can write to")
    return path


@contextlib.contextmanager
def reserve(path: str | Path, replaceable: Callable[[Path], bool] = is_result_entry) -> Iterator[Path]:
    """Check ``path`` (:func:`check_directory`), create its parent, and hold the lock
    ``parent/.NAME.lock`` for the block; yields the resolved path.

    Raises OutputBusyError when another process holds the lock."""
    path = check_directory(path, replaceable)
    if path in _HELD:
        fd, depth = _HELD[path]
        _HELD[path] = (fd, depth + 1)
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = path.parent / f".{path.name}.lock"
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputBusyError(f"another run is writing to {str(path)!r} (it holds {str(lock)!r}); "
                                  "wait for it to finish or give another output directory") from None
        _HELD[path] = (fd, 1)
    try:
        yield path
    finally:
        fd, depth = _HELD.pop(path)
        if depth > 1:
            _HELD[path] = (fd, depth - 1)
        else:
            os.close(fd)   # releases the flock


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) for the block to write; renamed over
    ``path`` when the block succeeds, removed when it raises."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_directory(path: str | Path, replaceable: Callable[[Path], bool] = is_result_entry) -> Iterator[Path]:
    """A temporary directory beside ``path`` for the block to fill; on success it replaces
    ``path`` (a previous output directory is removed), on failure it is removed and ``path``
    is left as it was. Holds :func:`reserve` throughout."""
    with reserve(path, replaceable) as path:
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.tmp-"))
        try:
            yield tmp
            os.chmod(tmp, 0o777 & ~_umask())
            old = None
            if path.exists():
                old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.old-"))
                os.replace(path, old)
            os.replace(tmp, path)
            if old is not None:
                shutil.rmtree(old)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def write_concurrently(writers: Mapping[str, Callable[[], Path]]) -> dict[str, Path]:
    """Run the file ``writers`` (name -> a function that writes one file and returns its path) at
    once and return their paths by name, in the order given.

    The first runs in this process, each other one in a forked child process, which the parent
    waits for (so the files are all written when this returns). Forking happens only where it
    is safe: on Linux, from a process running one thread; elsewhere, and for a single writer,
    they run in turn. A child ignores SIGINT and SIGTERM (the parent decides what a signal
    does; ``synth`` lets the files be finished) and leaves by ``os._exit``. An exception in a
    child is raised again in the parent (as a LinkageMicpError with its text when it cannot be
    pickled); when several writers fail, the first one's exception is raised.
    """
    if _PREFORKED and _PREFORKED[-1].usable(writers):
        return _PREFORKED[-1].write(writers)
    items = list(writers.items())
    if len(items) < 2 or not _can_fork():
        return {name: write() for name, write in items}
    sys.stdout.flush()
    sys.stderr.flush()
    children = [(name, *_fork(write)) for name, write in items[1:]]
    outcomes: dict[str, tuple[bool, object]] = {}
    try:
        outcomes[items[0][0]] = (True, items[0][1]())
    except BaseException as exc:
        outcomes[items[0][0]] = (False, exc)
    for name, pid, reader in children:
        outcomes[name] = _join(name, pid, reader)
    for name, _ in items:
        ok, value = outcomes[name]
        if not ok:
            raise value
    return {name: outcomes[name][1] for name, _ in items}


class Preforked:
    """A process forked on entry (where :func:`write_concurrently` may fork) that runs
    ``prepare()`` (imports, a first drawing) while the caller computes, then the writers
    :func:`write_concurrently` is given inside the ``with`` block (when they pickle; else they run as without it): the
    figure and the animation are drawn by modules already imported. The process ignores SIGINT
    and SIGTERM and leaves when the block ends (or the caller dies: its pipe closes).

    ``synth`` enters one before its search: on two cores the imports cost the run nothing."""

    def __init__(self, prepare: Callable[[], object] | None = None) -> None:
        self.prepare = prepare
        self._pid: int | None = None
        self._pipe = None

    def __enter__(self) -> Preforked:
        if _can_fork():
            from multiprocessing import Pipe

            sys.stdout.flush()
            sys.stderr.flush()
            mine, theirs = Pipe()
            pid = os.fork()
            if pid == 0:   # the child: never returns
                mine.close()
                _serve(theirs, self.prepare)
            theirs.close()
            self._pid, self._pipe = pid, mine
            _PREFORKED.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pid is None:
            return
        _PREFORKED.remove(self)
        self._pipe.close()   # the child reads EOF and leaves
        os.waitpid(self._pid, 0)
        self._pid = None

    def usable(self, writers: Mapping[str, Callable[[], Path]]) -> bool:
        """True while the process runs and ``writers`` can be sent to it (they pickle)."""
        try:
            return self._pid is not None and bool(pickle.dumps(dict(writers)))
        except (pickle.PicklingError, AttributeError, TypeError):
            return False

    def write(self, writers: Mapping[str, Callable[[], Path]]) -> dict[str, Path]:
        """:func:`write_concurrently` of ``writers`` in the process; its exception raised here."""
        self._pipe.send(dict(writers))
        try:
            ok, value = self._pipe.recv()
        except EOFError:
            raise LinkageMicpError("the process writing the files ended without a result; run again") from None
        if not ok:
            raise value
        return value


_PREFORKED: list[Preforked] = []
"""The :class:`Preforked` processes this process has entered, the last one used."""


def _serve(pipe, prepare: Callable[[], object] | None) -> None:
    """The loop of a :class:`Preforked` child: ``prepare()``, then write what it is sent."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        _PREFORKED.clear()
        if prepare is not None:
            with contextlib.suppress(Exception):   # only a head start: the writers import what they need
                prepare()
        while True:
            try:
                writers = pipe.recv()
            except EOFError:
                break
            try:
                outcome = (True, write_concurrently(writers))
            except BaseException as exc:
                outcome = (False, exc)
            try:
                pipe.send(outcome)
            except Exception:
                pipe.send((False, LinkageMicpError(f"{type(outcome[1]).__name__}: {outcome[1]}")))
    finally:
        os._exit(0)


def _can_fork() -> bool:
    """Whether :func:`write_concurrently` may fork: Linux, and no thread but this one."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


def _fork(write: Callable[[], Path]) -> tuple[int, int]:
    """A child process running ``write``, its outcome pickled to a pipe: (pid, read end)."""
    reader, writer = os.pipe()
    pid = os.fork()
    if pid:
        os.close(writer)
        return pid, reader
    try:   # the child: never returns
        os.close(reader)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            outcome = (True, write())
        except BaseException as exc:
            outcome = (False, exc)
        try:
            payload = pickle.dumps(outcome)
        except Exception:
            payload = pickle.dumps((False, LinkageMicpError(f"{type(outcome[1]).__name__}: {outcome[1]}")))
        with os.fdopen(writer, "wb") as pipe:
            pipe.write(payload)
    finally:
        os._exit(0)


def _join(name: str, pid: int, reader: int) -> tuple[bool, object]:
    """The outcome a child of :func:`_fork` sent for writer ``name``, once it has exited."""
    with os.fdopen(reader, "rb") as pipe:
        payload = pipe.read()
    _, status = os.waitpid(pid, 0)
    if not payload:
        return False, LinkageMicpError(f"the process writing {name} ended without a result (wait status {status}); "
                                       "run again")
    return pickle.loads(payload)


def _umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def read_input(path: str | Path, parse: Callable[[str], T], error: type[LinkageMicpError], kind: str,
               expected: str) -> T:
    """``parse`` of the UTF-8 text of the input file ``path``; a file that cannot be read, is not
    text, or does not parse raises ``error`` in one line naming the path (``kind``, e.g. ``"target
    file"``, says what it is; ``expected`` the right kind of file, e.g. ``"a CSV file with header
    'x,y'"``)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"cannot read {kind} {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a UTF-8 text file (byte {exc.start}); give {expected}") from None
    try:
        return parse(text)
    except error as exc:
        raise error(f"{path}: {exc}") from None
