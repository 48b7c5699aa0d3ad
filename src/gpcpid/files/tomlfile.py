"""Reading a user's TOML file (a scenario, a vehicle) with the one-line errors of the CLI.

:func:`read_toml` bounds the file's size (:data:`gpcpid.resources.MAX_SCENARIO_BYTES`) before
reading it, and turns every way the read can fail into one :class:`gpcpid.errors.InputError`
naming ``field`` (the file) or, for an integer longer than Python converts, the dotted key that
holds it (``table.key``).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import tomllib

from gpcpid.errors import InputError
from gpcpid.resources import MAX_SCENARIO_BYTES

__all__ = ["long_integer_key", "read_toml"]


def read_toml(path: str | Path, *, field: str, not_found: str = "file not found",
              directory: str | None = None) -> dict[str, Any]:
    """The parsed TOML file ``path``; errors name ``field`` (``not_found``: the message of a
    missing file; ``directory``: of a directory, default ``not_found``)."""
    p = Path(path)
    text = ""
    try:
        if p.is_dir():
            raise InputError(field, directory or not_found, str(path))
        if not p.is_file():
            raise InputError(field, not_found, str(path))
        if p.stat().st_size > MAX_SCENARIO_BYTES:
            raise InputError(field, f"file larger than {MAX_SCENARIO_BYTES} bytes", str(path))
        text = p.read_text(encoding="utf-8")
        return tomllib.loads(text)
    except InputError:
        raise
    except RecursionError:
        raise InputError(field, "tables and arrays nested too deeply", str(path)) from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(field, f"cannot read file ({err.__class__.__name__})",
                         str(path)) from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(field, f"invalid TOML: {str(err).splitlines()[0]}",
                         str(path)) from None
    except ValueError:  # tomllib's int() of an integer past Python's digit limit
        raise InputError(long_integer_key(text, field), "integers must have at most "
                         f"{sys.get_int_max_str_digits() or 4300} digits", str(path)) from None


def long_integer_key(text: str, default: str) -> str:
    """The dotted key (``table.key``) of the first integer in ``text`` longer than Python
    converts (``default`` when it is not on a ``key = value`` line)."""
    limit = sys.get_int_max_str_digits() or 4300
    table = ""
    for line in text.splitlines():
        head = re.match(r"^\s*\[+\s*([^\]]+?)\s*\]+", line)
        if head:
            table = head.group(1).replace('"', "").replace(" ", "")
            continue
        m = re.match(r"^\s*([A-Za-z0-9_.\-\"' ]+?)\s*=\s*[+-]?([0-9_]+)", line)
        if m and len(m.group(2).replace("_", "")) > limit:
            key = m.group(1).replace('"', "").replace("'", "").replace(" ", "")
            return f"{table}.{key}" if table else key
    return default
