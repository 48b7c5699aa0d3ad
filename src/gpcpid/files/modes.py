"""File modes of the outputs: what the process's umask gives, never private ones.

Temporary files made with :func:`tempfile.mkstemp` (mode 0600) or directories made with
``mkdtemp`` (0700) keep their private mode through the rename that publishes them; the writers
of :mod:`gpcpid.files` call :func:`public_mode` on what they publish, so outputs get
``0o666 & ~umask`` (files) and ``0o777 & ~umask`` (directories), like any file the user's
shell creates.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

__all__ = ["current_umask", "public_mode"]

_lock = threading.Lock()


def current_umask() -> int:
    """The process's umask, read without changing it where the kernel reports it
    (``/proc/self/status``, Linux >= 4.7), else by setting and restoring it at once."""
    try:
        with open("/proc/self/status", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _lock:
        mask = os.umask(0o077)
        os.umask(mask)
    return mask


def public_mode(path: str | os.PathLike[str], directory: bool | None = None) -> None:
    """Give ``path`` the mode the umask gives a new file (``0o666 & ~umask``) or directory
    (``0o777 & ~umask``); ``directory`` None: by what ``path`` is. Links are left alone."""
    p = Path(path)
    if p.is_symlink():
        return
    if directory is None:
        directory = p.is_dir()
    os.chmod(p, (0o777 if directory else 0o666) & ~current_umask())
