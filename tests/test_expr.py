"""Tests for the safe rational-function parser :mod:`gpcpid.lti.expr`."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcpid.errors import InputError
from gpcpid.lti.expr import MAX_LENGTH, parse_tf, parse_tf_control


@pytest.mark.parametrize(
    ("text", "num", "den"),
    [
        ("2*(s+0.5)/(s*(s+1)^2)", [2.0, 1.0], [1.0, 2.0, 1.0, 0.0]),
        ("1/(s+1)**3", [1.0], [1.0, 3.0, 3.0, 1.0]),
        ("(s^2+2*s+1)/(3*s^3+s)", [1 / 3, 2 / 3, 1 / 3], [1.0, 0.0, 1 / 3, 0.0]),
        ("-4.5e-2/(s*(s+0.1))", [-0.045], [1.0, 0.1, 0.0]),
        ("0.35 / (s * (s + 0.1))", [0.35], [1.0, 0.1, 0.0]),
        ("-s^2/(s^3+1)", [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0]),  # -(s^2), not (-s)^2
        ("(-s)^2/(s^3+1)", [1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0]),
        ("2", [2.0], [1.0]),
        ("+.5/(5.*s+1)", [0.1], [1.0, 0.2]),
        ("1.5E+1/(s+2.5e0)", [15.0], [1.0, 2.5]),
        ("1/(s+1)^(2)", [1.0], [1.0, 2.0, 1.0]),
        ("1/(s+1)^((2))", [1.0], [1.0, 2.0, 1.0]),
        ("(s+1)^0/(s+2)", [1.0], [1.0, 2.0]),
        ("(s+1)/s - 1", [1.0], [1.0, 0.0]),  # exact cancellation of the s terms
        ("1/s - 1/s + 1/(s+1)", [1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]),  # nothing cancelled
        ("(0.1*3 - 0.3 + 1)/s", [1.0], [1.0, 0.0]),  # round-off 0.1*3 - 0.3 is exact zero
        ("\t1 /\n(s + 1) ", [1.0], [1.0, 1.0]),
        ("1/(2*s/(s+1))", [0.5, 0.5], [1.0, 0.0]),
    ],
)
def test_examples(text: str, num: list[float], den: list[float]) -> None:
    n, d = parse_tf(text)
    np.testing.assert_allclose(n, num, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(d, den, rtol=1e-14, atol=1e-15)
    assert d[0] == 1.0
    assert len(n) <= len(d)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "empty"),
        ("   ", "empty"),
        ("x", "unknown name 'x' at position 1"),
        ("sin(s)", "unknown name 'sin'"),
        ("__import__('os').system('true')", "unknown name '__import__'"),
        ("exp(-s)/(s+1)", "unknown name 'exp'"),
        ("1/(s+1) & 2", "unexpected character '&' at position 9"),
        ("s;1", "unexpected character ';'"),
        ("s\x00", "unexpected character '\\x00'"),
        ("1/(s+1", "unbalanced parentheses"),
        ("1/(s+1))", "unbalanced parentheses"),
        ("((s)", "unbalanced parentheses"),
        ("1/()", "expected a number, s or '('"),
        ("1/(s+1)^1.5", "not an integer literal"),
        ("1/(s+1)^2.0", "not an integer literal"),
        ("1/(s+1)^1e1", "not an integer literal"),
        ("1/(s+1)^-1", "negative exponent"),
        ("1/(s+1)^(-2)", "negative exponent"),
        ("1/(s+1)^s", "non-negative integer literal"),
        ("1/(s+1)^(1+1)", "expected ')'"),
        ("1/(s+1)^51", "too large"),
        ("1/(s+1)^2^2", "chained power"),
        ("1/(s-s)", "division by the zero polynomial"),
        ("1/0", "division by the zero polynomial"),
        ("0/(s+1)", "identically zero"),
        ("s - s", "identically zero"),
        ("s^3/(s^2+1)", "improper transfer function (numerator degree 3 > denominator "
                        "degree 2); only proper ones are allowed"),
        ("s", "improper"),
        ("1e999/s", "not finite"),
        ("1e300*1e300/s", "overflow"),
        ("2s/(s+1)", "missing operator"),
        ("(s+1)(s+2)/(s^3)", "missing operator"),
        ("1+", "ends too early"),
        ("1//s", "expected a number"),
        ("((s+1)^50)^50", "degree exceeds"),
        ("(" * 150 + "s" + ")" * 150, "nesting"),
        ("-" * 500 + "1", "nesting"),
        ("1/(s+1)" + " " * MAX_LENGTH, "too long"),
        ("0^0", "power 0"),
        ("é/s", "unexpected character 'é'"),
        ("\uff11/s", "unexpected character"),  # full-width digit one
    ],
)
def test_errors(text: str, fragment: str) -> None:
    with pytest.raises(InputError) as exc:
        parse_tf(text)
    msg = str(exc.value)
    assert msg.startswith("tf: ")
    assert "\n" not in msg and "\r" not in msg
    assert fragment in msg
    assert exc.value.field == "tf"


def test_example_message_and_field() -> None:
    with pytest.raises(InputError) as exc:
        parse_tf("s+1&", field="plant")
    assert str(exc.value) == ("plant: unexpected character '&' at position 4; allowed: "
                              "numbers, s, + - * / ^ ** and parentheses")


def test_non_string() -> None:
    with pytest.raises(InputError, match="must be a string"):
        parse_tf(1.0)  # type: ignore[arg-type]


def test_no_eval_side_effects(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    def boom(*a: object, **k: object) -> None:
        raise AssertionError("eval/exec must never be called")

    monkeypatch.setattr(builtins, "eval", boom)
    monkeypatch.setattr(builtins, "exec", boom)
    assert parse_tf("1/(s+1)")[1].tolist() == [1.0, 1.0]
    with pytest.raises(InputError):
        parse_tf("__import__('os').system('echo pwned')")


def test_control_object() -> None:
    G = parse_tf_control("2*(s+0.5)/(s*(s+1)^2)")
    assert G.dt == 0
    s = 0.3 + 1.7j
    assert G(s) == pytest.approx(2 * (s + 0.5) / (s * (s + 1) ** 2), rel=1e-13)


def _poly_text(c: list[int]) -> str:
    """Descending integer coefficients -> 'a*s^n + ...' text."""
    n = len(c) - 1
    return "+".join(f"({ci})*s^{n - i}" for i, ci in enumerate(c))


coef = st.integers(min_value=-9, max_value=9)


@settings(max_examples=60, deadline=None)
@given(st.lists(coef, min_size=1, max_size=4), st.lists(coef, min_size=3, max_size=3),
       st.integers(min_value=1, max_value=9))
def test_random_polynomial_ratio(nc: list[int], dc: list[int], extra: int) -> None:
    # denominator of degree 3 >= numerator degree, with a nonzero leading coefficient
    dc = [extra, *dc]
    num = np.trim_zeros(np.array(nc, float), "f")
    text = f"({_poly_text(nc)})/({_poly_text(dc)})"
    if num.size == 0:
        with pytest.raises(InputError, match="identically zero"):
            parse_tf(text)
        return
    n, d = parse_tf(text)
    np.testing.assert_allclose(d, np.array(dc, float) / extra, rtol=1e-14)
    np.testing.assert_allclose(n, num / extra, rtol=1e-14)


@settings(max_examples=40, deadline=None)
@given(st.text(alphabet="s0123456789.+-*/^() e", max_size=30))
def test_garbage_only_inputerror(text: str) -> None:
    """Arbitrary strings over the grammar's alphabet either parse or raise InputError."""
    try:
        n, d = parse_tf(text)
    except InputError as exc:
        msg = str(exc)
        n = d = None
    if n is None or d is None:
        assert "\n" not in msg
        return
    assert d[0] == 1.0 and len(n) <= len(d)
    assert np.all(np.isfinite(n)) and np.all(np.isfinite(d))
