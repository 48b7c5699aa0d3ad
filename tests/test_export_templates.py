"""The C templates of the export (gpcpid/export/templates): every one a generator uses is
shipped with the package, and the ``${name}`` rendering is strict and evaluates nothing."""

import re
from importlib import resources
from pathlib import Path

import pytest

import gpcpid.export as export_pkg
from gpcpid.export.templates import blocks, render, template

TEMPLATES = resources.files("gpcpid.export").joinpath("templates")


def test_every_template_a_generator_names_is_shipped():
    src = Path(export_pkg.__file__).parent
    named = set()
    for p in src.glob("*.py"):
        named |= set(re.findall(r'"(\w+\.[ch])"', p.read_text()))
    shipped = {p.name for p in TEMPLATES.iterdir() if p.name.endswith((".c", ".h"))}
    named -= {"gpcpid_autopilot.h", "gpcpid_autopilot.c", "gpcpid_replay.c", "gpcpid_selftest.c"}
    assert named and named <= shipped, named - shipped
    assert shipped <= named, f"unused templates: {shipped - named}"
    for name in shipped:  # ASCII, ends with a newline, no leading blank line
        text = template(name)
        assert text.endswith("\n") and not text.startswith("\n"), name


def test_render_is_strict_and_inserts_values_verbatim():
    # reference_output_raw.c has no placeholder: any value is refused
    with pytest.raises(KeyError, match="no placeholder"):
        render("reference_output_raw.c", x="1")
    with pytest.raises(KeyError, match="no value"):
        render("reference_smoothing.c", omega="1.0")
    vals = dict.fromkeys(("ad00", "ad01", "ad10", "ad11", "bd0", "bd1"), "${omega}")
    text = render("reference_smoothing.c", omega="__import__('os')", **vals)
    assert "omega = __import__('os') rad/s" in text
    assert text.count("${omega}") == 6  # a value is never scanned again


def test_line_placeholders_stand_for_whole_lines():
    common = {"accel": "A", "ts": "T", "output": "    rc = x1;"}
    without = render("reference_model.c", smoothing_filter="", **common)
    with_two = render("reference_model.c", smoothing_filter="/* a */\n/* b */", **common)
    assert "${" not in without and "    rc = x1;\n    d = ref_accel" in without
    assert with_two.replace("/* a */\n/* b */\n", "") == without
    assert blocks("x", "", "y") == "\n\nx\n\ny"
