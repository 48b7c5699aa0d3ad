"""The C templates of the export (``gpcpid/export/templates/*.c``, ``*.h``) and their rendering.

A template is a C file with placeholders ``${name}``, filled from keyword arguments only (no
expression is ever evaluated; a value is inserted as it is and never scanned again):

* ``${name}`` alone on its line stands for whole lines: the line is replaced by the value's
  lines (a value without a final newline gets one), or removed when the value is empty;
* ``${name}`` inside a line is replaced by the value.

Every placeholder must get a value and every value must be used (a mistake fails loudly).
"""

from __future__ import annotations

import re
from functools import cache
from importlib import resources

__all__ = ["blocks", "render", "template"]

_PLACEHOLDER = re.compile(r"^\$\{(\w+)\}\n|\$\{(\w+)\}", re.MULTILINE)


@cache
def template(name: str) -> str:
    """The text of the template file ``name`` (shipped as package data)."""
    return (resources.files("gpcpid.export").joinpath("templates", name)
            .read_text(encoding="ascii"))


def render(name: str, **values: str) -> str:
    """The template ``name`` with its placeholders replaced by ``values``."""
    used: set[str] = set()

    def fill(m: re.Match[str]) -> str:
        key = m.group(1) or m.group(2)
        if key not in values:
            raise KeyError(f"template {name}: no value for ${{{key}}}")
        used.add(key)
        value = values[key]
        if m.group(1) is None or not value or value.endswith("\n"):
            return value
        return value + "\n"

    text = _PLACEHOLDER.sub(fill, template(name))
    unused = sorted(set(values) - used)
    if unused:
        raise KeyError(f"template {name}: no placeholder for {', '.join(unused)}")
    return text


def blocks(*texts: str) -> str:
    """Optional top-level blocks of a generated file, each after two blank lines (the spacing
    between the file's functions); empty texts are left out."""
    return "".join("\n\n" + t for t in texts if t)
