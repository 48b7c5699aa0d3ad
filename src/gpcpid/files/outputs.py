"""The output rule, the output lock, staged (all-or-nothing) outputs and clean exits.

Every command that writes (``simulate``, ``campaign``, ``sweep``, ``reproduce``, ``export``)
follows one rule (``docs/reliability.md``):

Output rule (:func:`check_out`)
    ``--out`` is a non-empty path (at most 4096 bytes, 255 per component, no NUL or control
    characters) whose parent directory exists and is writable; parents are never created.
    An existing target must be a directory that is empty or holds only what the same command
    writes (:data:`COMMAND_FILES`); anything else is refused before any work.
Staging (:func:`staged_dir`)
    ``simulate``, ``sweep``, ``reproduce`` and ``export`` write their files into a hidden temporary
    directory beside the target (``.NAME.gpcpid-tmp-PID-RANDOM``), then swap it in with one
    atomic rename (``renameat2(RENAME_EXCHANGE)`` on Linux), so the target holds either all
    files of the new result or the previous result, never a mix; the previous result is then
    deleted. ``campaign`` writes its resumable dataset in place (each part atomically).
Lock (:class:`OutputLock`)
    While a command writes a target it holds ``fcntl.flock`` on ``.NAME.gpcpid-lock`` beside
    it; the file records ``pid``, ``host``, ``started`` and ``command``. A second command on the
    same target gets a one-line error (exit 2). The kernel releases a killed holder's lock, so
    a stale lock file is taken over by the next command; it is deleted on release.
Faults (:func:`cli_guard`)
    SIGINT, SIGTERM and SIGHUP become :class:`Interrupted`, so every ``finally`` runs and every
    temporary file is removed; OS errors (full disk, permission) and any other exception become
    one stderr line and a non-zero exit code (:data:`EXIT_CODES`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import datetime as _dt
import errno
import json
import logging
import os
import re
import secrets
import shutil
import signal
import socket
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, ClassVar

from gpcpid.errors import InputError
from gpcpid.files.modes import public_mode
from gpcpid.resources import MAX_COMPONENT_BYTES, MAX_PATH_BYTES

__all__ = [
    "COMMAND_FILES",
    "EXIT_CODES",
    "OUTPUT_DIRS",
    "Interrupted",
    "OutputLock",
    "check_out",
    "check_out_file",
    "cli_guard",
    "fault_line",
    "is_own_output",
    "locked_out",
    "remove_stale_temps",
    "staged_dir",
]

# top-level names each command writes into its --out directory
COMMAND_FILES: dict[str, frozenset[str]] = {
    "simulate": frozenset({"trace.csv", "metrics.json", "design.json", "roll.png"}),
    "campaign": frozenset({"campaign.json", "runs.parquet", "summary.json"}),
    "fly": frozenset({"trace.csv", "metrics.json", "along.csv", "flight.png", "gains.png",
                      "along.png"}),
    "sweep": frozenset({"sweep.csv", "schedule.csv", "heatmaps.png", "sweep.json",
                        "schedule_along.csv",
                        "pwpf_sweep.csv", "pwpf_tradeoff.png", "pwpf_sweep.json"}),  # --pwpf
    "reproduce": frozenset({"claims.json", "report.md", "report.html", "figures"}),
    "export": frozenset({"gpcpid_autopilot.h", "gpcpid_autopilot.c", "gpcpid_replay.c",
                         "gpcpid_selftest.c"}),
    "analyze": frozenset({f"{name}.{ext}" for name in ("bode", "nyquist", "sensitivity",
                                                       "disk_margins", "step")
                          for ext in ("png", "svg", "csv")} | {"margins.json", "analysis.json"}),
    # gpcpid.compare.runner.COMPARE_FILES (+ a figures directory)
    "compare": frozenset({"compare.csv", "compare.md", "compare.html", "figures",
                          *(f"compare_{f}.{e}" for f in ("step", "disturbance", "noise")
                            for e in ("png", "svg"))}),
}

# the outputs among COMMAND_FILES that are directories (of regular files); every other output
# is a regular file. An entry of an output's name but of another kind (a directory named
# trace.csv, a link) is not ours: it is foreign, and the directory is refused.
OUTPUT_DIRS = frozenset({"runs.parquet", "figures"})

#: exit codes: input error 2; a fault while working (full disk, I/O or permission error,
#: a failed worker, an internal error) 1; a signal 128 + its number (SIGINT 130, SIGTERM 143)
EXIT_CODES = {"input": 2, "fault": 1, "SIGINT": 130, "SIGTERM": 143, "SIGHUP": 129}

_TMP_RE = re.compile(r"^\.(?P<name>.+)\.gpcpid-tmp-(?P<pid>\d+)-[0-9a-f]+$")


class Interrupted(BaseException):
    """A termination signal arrived (raised from the signal handler, like KeyboardInterrupt,
    so that every ``finally`` block runs)."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        super().__init__(signal.Signals(signum).name)


# ---------------------------------------------------------------------------------------
# the output rule


def is_own_output(entry: os.DirEntry[str], allowed: frozenset[str]) -> bool:
    """Whether a directory entry is what a command writes: one of its output names, of the
    output's kind (:data:`OUTPUT_DIRS` are directories of regular files, the rest regular
    files), never a link. The kind is checked, not only the name: the output rule must never
    replace (delete) a user's entry that merely has an output's name."""
    if entry.name not in allowed or entry.is_symlink():
        return False
    if entry.name not in OUTPUT_DIRS:
        return entry.is_file(follow_symlinks=False)
    if not entry.is_dir(follow_symlinks=False):
        return False
    return all(not e.is_symlink() and e.is_file(follow_symlinks=False)
               for e in os.scandir(entry.path))


def _checked_path(out: Any, field: str, what: str) -> tuple[Path, str]:
    """The checks shared by a directory and a file output: a non-empty, encodable,
    bounded path (``what``: "directory path" or "file path ending in .csv") whose parent
    directory exists and is writable."""
    if not isinstance(out, (str, os.PathLike)):
        raise InputError(field, f"must be a {what}", type(out).__name__)
    text = os.fspath(out)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text.strip():
        raise InputError(field, f"must be a non-empty {what}", text)
    if any(ord(c) < 32 for c in text):
        raise InputError(field, "must not contain NUL, newline or other control characters")
    try:
        raw = os.fsencode(text)
    except UnicodeError:
        raise InputError(field, "must be encodable in the filesystem encoding") from None
    if len(raw) > MAX_PATH_BYTES or any(len(c) > MAX_COMPONENT_BYTES for c in raw.split(b"/")):
        raise InputError(field, f"path at most {MAX_PATH_BYTES} bytes and "
                         f"{MAX_COMPONENT_BYTES} bytes per name", f"{len(raw)} bytes")
    p = Path(text)
    if p.name in ("", ".", ".."):
        raise InputError(field, "must name a directory (not '.', '..' or '/')"
                         if what == "directory path" else f"must be a {what}", text)
    try:
        parent = p.absolute().parent
        st_parent = parent.is_dir()
    except OSError as e:
        raise InputError(field, f"cannot inspect the parent directory ({e.strerror})",
                         text) from None
    if not st_parent:
        raise InputError(field, "parent directory must exist (it is not created)", str(parent))
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(field, "parent directory must be writable", str(parent))
    return p, text


def check_out_file(out: Any, command: str, headers: tuple[str, ...],
                   field: str = "--out") -> Path:
    """The output rule for a command whose output is one ``.csv`` file (``gpcpid
    trajectory``): the path checks of a directory output; an existing file is replaced only
    when it is a previous output of ``command`` (its first line is one of ``headers``), a
    directory or link of that name is refused. Returns the path; writes nothing."""
    p, text = _checked_path(out, field, "file path ending in .csv")
    if not p.name.lower().endswith(".csv") or p.name.lower() == ".csv":
        raise InputError(field, f"must name a .csv file (the {command} output)", text)
    if p.is_symlink() or (p.exists() and not p.is_file()):
        raise InputError(field, "must be a regular file (a directory or link of that name "
                         "exists)", text)
    if p.exists():
        try:
            with open(p, encoding="utf-8", errors="replace") as fh:
                first = fh.readline(4096).rstrip("\r\n")
        except OSError:
            first = None
        if first not in headers:
            raise InputError(field, f"exists and is not a previous `gpcpid {command}` output; "
                             "choose a new file", text)
    return p


def check_out(out: Any, command: str, field: str = "--out") -> Path:
    """Check ``out`` against the output rule (module docstring) for ``command``; returns it
    as a :class:`~pathlib.Path`. Writes nothing."""
    p, text = _checked_path(out, field, "directory path")
    if p.is_symlink() or (p.exists() and not p.is_dir()):
        raise InputError(field, "must be a directory (a file or link of that name exists)",
                         text)
    if p.exists():
        if not os.access(p, os.W_OK | os.X_OK | os.R_OK):
            raise InputError(field, "existing directory must be readable and writable", text)
        allowed = COMMAND_FILES.get(command, frozenset())
        try:
            foreign = sorted(e.name for e in os.scandir(p) if not is_own_output(e, allowed))
        except OSError as e:
            raise InputError(field, f"cannot list the directory ({e.strerror})", text) from None
        if foreign:
            raise InputError(field, f"exists and holds files that are not a previous "
                             f"`gpcpid {command}` output ({', '.join(foreign[:3])}"
                             f"{', ...' if len(foreign) > 3 else ''}); choose a new or empty "
                             "directory", text)
    return p


# ---------------------------------------------------------------------------------------
# lock


class OutputLock:
    """Exclusive lock of an output target: ``fcntl.flock`` on ``.NAME.gpcpid-lock`` beside it.

    ``with OutputLock(out, "campaign"):`` -- raises :class:`InputError` (field ``field``) at
    once when another process holds it. A lock file left by a killed process is not held by
    anyone (the kernel drops a dead process's locks) and is taken over. Re-entrant within one
    process (nested ``with`` blocks on the same target share the lock)."""

    _held: ClassVar[dict[str, list[Any]]] = {}  # lock path -> [fd, depth, pid]

    def __init__(self, out: str | os.PathLike[str], command: str, field: str = "--out") -> None:
        self.target = Path(out).absolute()
        self.path = self.target.parent / f".{self.target.name}.gpcpid-lock"
        self.command = command
        self.field = field
        self.fd: int | None = None
        self.took_over: dict[str, Any] | None = None

    def acquire(self) -> OutputLock:
        import fcntl  # POSIX only: imported where a lock is taken

        if not self.target.parent.is_dir():
            raise InputError(self.field, "parent directory must exist (it is not created)",
                             str(self.target.parent))
        key = str(self.path)
        held = OutputLock._held.get(key)
        if held is not None and held[2] == os.getpid():
            held[1] += 1
            self.fd = held[0]
            return self
        for _ in range(100):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                info = _read_lock(fd)
                os.close(fd)
                if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                who = (f" (pid {info.get('pid')} on {info.get('host')} since "
                       f"{info.get('started')})" if info else "")
                raise InputError(self.field, f"in use by another gpcpid "
                                 f"{info.get('command', 'command')}{who}; wait for it to "
                                 "finish or use another directory",
                                 str(self.target)) from None
            try:
                same = _same_file(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:  # the previous holder unlinked it between our open and flock
                os.close(fd)
                continue
            old = _read_lock(fd)
            self.took_over = old or None
            rec = {"pid": os.getpid(), "host": socket.gethostname(),
                   "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                   "command": self.command}
            if old:
                rec["took_over"] = old
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(rec) + "\n").encode(), 0)
            self.fd = fd
            OutputLock._held[key] = [fd, 1, os.getpid()]
            return self
        raise InputError(self.field, "could not lock the output (lock file keeps changing)",
                         str(self.target))

    def release(self) -> None:
        if self.fd is None:
            return
        held = OutputLock._held.get(str(self.path))
        if held is not None and held[0] == self.fd:
            held[1] -= 1
            if held[1] > 0:
                self.fd = None
                return
            del OutputLock._held[str(self.path)]
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with contextlib.suppress(OSError):
            os.close(self.fd)
        self.fd = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _same_file(a: os.stat_result, b: os.stat_result) -> bool:
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _read_lock(fd: int) -> dict[str, Any]:
    try:
        data = os.pread(fd, 4096, 0)
        rec = json.loads(data.decode()) if data.strip() else {}
        return rec if isinstance(rec, dict) else {}
    except (OSError, ValueError, UnicodeDecodeError):
        return {}


@contextlib.contextmanager
def locked_out(out: Any, command: str, field: str = "--out") -> Iterator[Path]:
    """The output rule (:func:`check_out`) and the target's :class:`OutputLock`, taken before
    the command starts working and held until the block ends (a second command on the same
    target is refused at once, not after its work); yields the checked path. The
    :func:`staged_dir` inside shares the lock (it is re-entrant)."""
    target = check_out(out, command, field)
    with OutputLock(target, command, field):
        remove_stale_temps(target)
        yield target


# ---------------------------------------------------------------------------------------
# staged outputs


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temps(out: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary directories of ``out`` left by killed processes (name
    ``.NAME.gpcpid-tmp-PID-...`` with ``PID`` no longer running). Call with the lock held."""
    target = Path(out).absolute()
    removed = []
    with contextlib.suppress(OSError):
        for e in os.scandir(target.parent):
            m = _TMP_RE.match(e.name)
            if m and m.group("name") == target.name and not _pid_alive(int(m.group("pid"))):
                shutil.rmtree(e.path, ignore_errors=True)
                removed.append(Path(e.path))
    return removed


_RENAME_EXCHANGE = 2
_libc: Any = None


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2``); False where unsupported."""
    global _libc
    if not sys.platform.startswith("linux"):
        return False
    try:
        if _libc is None:
            _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = _libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd = -100
    r = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE)
    if r == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


@contextlib.contextmanager
def staged_dir(out: str | os.PathLike[str], command: str, field: str = "--out",
               lock: bool = True) -> Iterator[Path]:
    """Yield an empty temporary directory beside ``out``; when the block ends normally it
    replaces ``out`` as a whole (atomic swap), else it is deleted and ``out`` is unchanged.

    The output rule is checked first and again just before the swap; with ``lock`` the
    target's :class:`OutputLock` is held throughout."""
    target = check_out(out, command, field)
    abs_t = target.absolute()
    with contextlib.ExitStack() as stack:
        if lock:
            stack.enter_context(OutputLock(abs_t, command, field))
            remove_stale_temps(abs_t)
        tmp = abs_t.parent / f".{abs_t.name}.gpcpid-tmp-{os.getpid()}-{secrets.token_hex(4)}"
        os.mkdir(tmp)
        try:
            yield tmp
            check_out(abs_t, command, field)
            _apply_umask(tmp)
            if abs_t.exists():
                if not _exchange(tmp, abs_t):
                    old = tmp.with_name(tmp.name + "-old")
                    os.rename(abs_t, old)
                    os.rename(tmp, abs_t)
                    os.rename(old, tmp)
            else:
                os.rename(tmp, abs_t)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
            old = tmp.with_name(tmp.name + "-old")
            if old.exists():
                shutil.rmtree(old, ignore_errors=True)


def _apply_umask(tmp: Path) -> None:
    """``mkdtemp``-style private modes would survive the rename: give the staged directory
    the umask's normal directory mode (files are created with the normal mode already)."""
    public_mode(tmp, directory=True)
    for root, dirs, files in os.walk(tmp):
        for name in dirs:
            public_mode(os.path.join(root, name), directory=True)
        for name in files:
            public_mode(os.path.join(root, name), directory=False)


# ---------------------------------------------------------------------------------------
# clean exits


def fault_line(exc: BaseException) -> tuple[str, int]:
    """The one stderr line (without the ``gpcpid: error: `` prefix) and exit code for
    ``exc``."""
    if isinstance(exc, InputError):
        return str(exc), EXIT_CODES["input"]
    if isinstance(exc, Interrupted):
        name = signal.Signals(exc.signum).name
        return (f"interrupted: {name} received; stopped and removed temporary files",
                128 + exc.signum)
    if isinstance(exc, KeyboardInterrupt):
        return ("interrupted: SIGINT received; stopped and removed temporary files",
                EXIT_CODES["SIGINT"])
    if isinstance(exc, OSError):
        code = errno.errorcode.get(exc.errno or 0, "")
        what = exc.strerror or str(exc) or exc.__class__.__name__
        where = exc.filename if exc.filename else ""
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            field = "disk"
        elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            field = "permission"
        else:
            field = "io"
        msg = f"{field}: {what}{f' [{code}]' if code else ''}"
        if where:
            msg += f" ({where})"
        return _one_line(msg + "; temporary files removed, the output is as before this "
                         "command (a campaign keeps its finished parts)"), EXIT_CODES["fault"]
    if isinstance(exc, MemoryError):
        return "memory: out of memory; reduce the size of the job", EXIT_CODES["fault"]
    text = str(exc).strip().splitlines()
    detail = f"{exc.__class__.__name__}: {text[0]}" if text else exc.__class__.__name__
    return _one_line(f"failed: {detail}"), EXIT_CODES["fault"]


def _one_line(s: str, limit: int = 500) -> str:
    s = " ".join(s.split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


#: seconds after a signal whose :class:`Interrupted` has not reached the command's boundary
#: (a library swallowed it: a bare ``except:`` or a finaliser) before it is raised once more
RESEND_AFTER_S = 10.0


@contextlib.contextmanager
def _signals_raise() -> Iterator[None]:
    """SIGTERM/SIGHUP (and SIGINT) raise :class:`Interrupted` once; signals arriving during the
    cleanup that follows are ignored so that the cleanup completes. Should the exception not
    reach the end of this block within :data:`RESEND_AFTER_S` (a library caught and dropped
    it, and the command went on working), the signal is sent again and raises once more."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired: dict[str, Any] = {"n": 0, "again": False, "over": threading.Event()}

    def resend(signum: int) -> None:
        if not fired["over"].wait(RESEND_AFTER_S):
            fired["again"] = True
            with contextlib.suppress(OSError):
                os.kill(os.getpid(), signum)

    def handler(signum: int, frame: Any) -> None:
        fired["n"] += 1
        if fired["n"] == 1:
            threading.Thread(target=resend, args=(signum,), daemon=True).start()
            raise Interrupted(signum)
        if fired["again"]:
            fired["again"] = False
            raise Interrupted(signum)

    sigs = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP")
                                              else [])
    old = {}
    for s in sigs:
        with contextlib.suppress(OSError, ValueError):
            old[s] = signal.signal(s, handler)
    try:
        yield
    finally:
        fired["over"].set()
        for s, h in old.items():
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(s, h)


def cli_guard(fn: Callable[[], Any], echo: Callable[[str], None]) -> tuple[Any, int | None]:
    """Run ``fn()`` with signals turned into exceptions and numerical warnings silenced;
    returns ``(result, None)`` or, after printing the one line with ``echo``,
    ``(None, exit_code)``."""
    import numpy as np  # deferred: `gpcpid --help` imports this module and not numpy

    with contextlib.ExitStack() as stack:
        stack.enter_context(warnings.catch_warnings())
        warnings.simplefilter("ignore")
        stack.enter_context(np.errstate(all="ignore"))
        for name in ("distributed", "tornado", "asyncio", "numba", "matplotlib"):
            lg = logging.getLogger(name)
            prev = lg.level
            lg.setLevel(logging.CRITICAL)
            stack.callback(lg.setLevel, prev)
        try:
            with _signals_raise():
                return fn(), None
        except SystemExit:
            raise
        except BaseException as exc:
            line, code = fault_line(exc)
            echo(line)
            return None, code
