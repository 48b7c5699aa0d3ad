"""Safe parser for a rational transfer function of ``s`` written as text.

The text is tokenised and parsed by a small recursive-descent parser; nothing is ever
passed to ``eval``, ``exec`` or ``ast``. Every sub-expression evaluates to a pair of
real polynomials ``(num, den)`` and the operators act as exact rational arithmetic
on such pairs (``a/b + c/d = (a d + c b)/(b d)`` and so on). Nothing is cancelled:
``(s+1)/(s+1)`` stays a first-order over first-order ratio. At the end the
denominator is made monic and leading zero coefficients are dropped.

Grammar (whitespace is ignored between tokens)::

    expr     := term (("+" | "-") term)*
    term     := unary (("*" | "/") unary)*
    unary    := ("+" | "-") unary | power
    power    := atom [("^" | "**") exponent]
    exponent := INTEGER | "(" exponent ")"
    atom     := NUMBER | "s" | "(" expr ")"

``NUMBER`` is an int, a decimal (``2``, ``0.5``, ``.5``, ``5.``) or scientific
(``1e-3``, ``2.5E+2``) literal; an exponent must be a non-negative integer literal
``<= 50``, optionally in parentheses. As usual ``-s^2`` means ``-(s^2)``. A chained
power ``s^2^3`` is refused (write ``(s^2)^3``), and so is implicit multiplication
(``2s``: write ``2*s``).

Positions in error messages are 1-based character columns of the input text.

Examples
--------
>>> num, den = parse_tf("2*(s+0.5)/(s*(s+1)^2)")
>>> num.tolist(), den.tolist()
([2.0, 1.0], [1.0, 2.0, 1.0, 0.0])
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from gpcpid.errors import InputError

__all__ = [
    "MAX_DEGREE",
    "MAX_EXPONENT",
    "MAX_LENGTH",
    "parse_tf",
    "parse_tf_control",
]

MAX_LENGTH = 1000
"""Longest accepted input text (characters)."""
MAX_EXPONENT = 50
"""Largest accepted integer exponent."""
MAX_DEGREE = 200
"""Largest polynomial degree any intermediate numerator or denominator may reach."""
_MAX_NESTING = 100

_ALLOWED = "allowed: numbers, s, + - * / ^ ** and parentheses"
_NUMBER_RE = re.compile(r"(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INT_RE = re.compile(r"[0-9]+")
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_WHITESPACE = " \t\r\n"
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class _Token:
    kind: str  # "num", "s", "op", "(", ")", "end"
    text: str
    pos: int  # 0-based index into the text


def _err(field: str, what: str) -> InputError:
    return InputError(field, f"{what}; {_ALLOWED}")


def _tokenize(text: str, field: str) -> list[_Token]:
    tokens: list[_Token] = []
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch in _WHITESPACE:
            i += 1
            continue
        if ch == "*" and i + 1 < n and text[i + 1] == "*":
            tokens.append(_Token("op", "^", i))
            i += 2
            continue
        if ch in "+-*/^":
            tokens.append(_Token("op", ch, i))
            i += 1
            continue
        if ch in "()":
            tokens.append(_Token(ch, ch, i))
            i += 1
            continue
        m = _NUMBER_RE.match(text, i)
        if m:
            tokens.append(_Token("num", m.group(0), i))
            i = m.end()
            continue
        m = _NAME_RE.match(text, i)
        if m:
            name = m.group(0)
            if name != "s":
                raise _err(field, f"unknown name {name!r} at position {i + 1}")
            tokens.append(_Token("s", name, i))
            i = m.end()
            continue
        raise _err(field, f"unexpected character {ch!r} at position {i + 1}")
    tokens.append(_Token("end", "", n))
    return tokens


# ---------------------------------------------------------------- polynomial arithmetic
# Polynomials are 1-D float arrays in ASCENDING powers while parsing (trailing zeros
# trimmed, the zero polynomial is ``[0.0]``); a value is a pair ``(num, den)``.

_Poly = np.ndarray
_Value = tuple[np.ndarray, np.ndarray]


def _trim(p: _Poly) -> _Poly:
    nz = np.flatnonzero(p)
    if nz.size == 0:
        return np.zeros(1)
    return p[: nz[-1] + 1]


def _is_zero(p: _Poly) -> bool:
    return not np.any(p)


def _clean(p: _Poly, bound: _Poly) -> _Poly:
    """Set to zero the coefficients that are pure round-off: ``|p_i| <= k eps bound_i``
    where ``bound_i`` is the sum of the absolute values of the terms that formed
    ``p_i``. Exact cancellation (``s - s``) is then exact even for decimals such as
    ``0.1*3 - 0.3``."""
    k = 4.0 * (len(p) + 1)
    roundoff = np.isfinite(bound) & (np.abs(p) <= k * _EPS * bound)
    out = np.where(roundoff, 0.0, p)
    return _trim(out)


def _mul(p: _Poly, q: _Poly) -> _Poly:
    return _clean(np.convolve(p, q), np.convolve(np.abs(p), np.abs(q)))


def _add(p: _Poly, q: _Poly, sign: float = 1.0) -> _Poly:
    n = max(len(p), len(q))
    a = np.zeros(n)
    b = np.zeros(n)
    a[: len(p)] = p
    b[: len(q)] = q
    return _clean(a + sign * b, np.abs(a) + np.abs(b))


def _deg(p: _Poly) -> int:
    return len(p) - 1


class _Parser:
    def __init__(self, text: str, field: str) -> None:
        self.text = text
        self.field = field
        self.tokens = _tokenize(text, field)
        self.i = 0
        self.depth = 0

    # -- helpers
    @property
    def tok(self) -> _Token:
        return self.tokens[self.i]

    def _advance(self) -> _Token:
        t = self.tokens[self.i]
        self.i += 1
        return t

    def _fail(self, what: str, tok: _Token | None = None) -> InputError:
        t = tok or self.tok
        where = "at the end" if t.kind == "end" else f"at position {t.pos + 1}"
        return _err(self.field, f"{what} {where}")

    def _describe(self, t: _Token) -> str:
        return "end of input" if t.kind == "end" else repr(t.text)

    def _check(self, v: _Value, tok: _Token) -> _Value:
        num, den = v
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise InputError(self.field, "coefficients overflow (non-finite) near position "
                             f"{tok.pos + 1}; use numbers of moderate size")
        if max(_deg(num), _deg(den)) > MAX_DEGREE:
            raise InputError(self.field, f"polynomial degree exceeds {MAX_DEGREE} near "
                             f"position {tok.pos + 1}")
        return v

    # -- grammar
    def parse(self) -> _Value:
        if self.tok.kind == "end":
            raise InputError(self.field, f"empty transfer function; {_ALLOWED}")
        v = self._expr()
        if self.tok.kind != "end":
            if self.tok.kind == ")":
                raise self._fail("unbalanced parentheses: unmatched ')'")
            raise self._after_operand()
        return v

    def _after_operand(self) -> InputError:
        """The error for a token that cannot follow a complete operand."""
        t = self.tok
        if t.kind in ("num", "s", "("):
            return self._fail(f"missing operator before {t.text!r} (implicit "
                              "multiplication is not supported, write '*')")
        return self._fail(f"unexpected {self._describe(t)}")

    def _enter(self) -> None:
        self.depth += 1
        if self.depth > _MAX_NESTING:
            raise self._fail(f"nesting deeper than {_MAX_NESTING} levels")

    def _expr(self) -> _Value:
        self._enter()
        left = self._term()
        while self.tok.kind == "op" and self.tok.text in "+-":
            op = self._advance()
            right = self._term()
            sign = 1.0 if op.text == "+" else -1.0
            (a, b), (c, d) = left, right
            num = _add(_mul(a, d), _mul(c, b), sign)
            left = self._check((num, _mul(b, d)), op)
        self.depth -= 1
        return left

    def _term(self) -> _Value:
        left = self._unary()
        while self.tok.kind == "op" and self.tok.text in "*/":
            op = self._advance()
            right = self._unary()
            (a, b), (c, d) = left, right
            if op.text == "*":
                left = self._check((_mul(a, c), _mul(b, d)), op)
            else:
                if _is_zero(c):
                    raise InputError(self.field, "division by the zero polynomial at "
                                     f"position {op.pos + 1}; a divisor must be a "
                                     "nonzero polynomial")
                left = self._check((_mul(a, d), _mul(b, c)), op)
        return left

    def _unary(self) -> _Value:
        if self.tok.kind == "op" and self.tok.text in "+-":
            op = self._advance()
            self._enter()
            num, den = self._unary()
            self.depth -= 1
            return (-num if op.text == "-" else num), den
        return self._power()

    def _power(self) -> _Value:
        base = self._atom()
        if self.tok.kind == "op" and self.tok.text == "^":
            op = self._advance()
            k = self._exponent(op)
            num, den = base
            if k == 0:
                if _is_zero(num):
                    raise InputError(self.field, "zero to the power 0 is undefined "
                                     f"(position {op.pos + 1})")
                return np.ones(1), np.ones(1)
            if k * max(_deg(num), _deg(den)) > MAX_DEGREE:
                raise InputError(self.field, f"polynomial degree exceeds {MAX_DEGREE} "
                                 f"near position {op.pos + 1}")
            pn, pd = np.ones(1), np.ones(1)
            for _ in range(k):
                pn, pd = _mul(pn, num), _mul(pd, den)
            base = self._check((pn, pd), op)
            if self.tok.kind == "op" and self.tok.text == "^":
                raise self._fail("chained power: add parentheses, e.g. (s^2)^3; found "
                                 "a second power")
        return base

    def _exponent(self, op: _Token) -> int:
        t = self.tok
        if t.kind == "(":
            self._advance()
            self._enter()
            k = self._exponent(op)
            self.depth -= 1
            if self.tok.kind != ")":
                raise self._fail("the exponent must be a non-negative integer literal; "
                                 f"expected ')' but found {self._describe(self.tok)}")
            self._advance()
            return k
        if t.kind == "op" and t.text == "-":
            raise self._fail("negative exponent (exponents must be non-negative integers)")
        if t.kind == "num":
            self._advance()
            if not _INT_RE.fullmatch(t.text):
                raise self._fail(f"exponent {t.text!r} is not an integer literal "
                                 f"(allowed: integers 0..{MAX_EXPONENT})", t)
            k = int(t.text)
            if k > MAX_EXPONENT:
                raise self._fail(f"exponent {k} is too large (allowed: integers "
                                 f"0..{MAX_EXPONENT})", t)
            return k
        raise self._fail("the exponent must be a non-negative integer literal; found "
                         f"{self._describe(t)}")

    def _atom(self) -> _Value:
        t = self.tok
        if t.kind == "num":
            self._advance()
            x = float(t.text)
            if not math.isfinite(x):
                raise InputError(self.field, f"number {t.text!r} at position {t.pos + 1} "
                                 "is not finite; only finite numbers are allowed")
            return np.array([x]), np.ones(1)
        if t.kind == "s":
            self._advance()
            return np.array([0.0, 1.0]), np.ones(1)
        if t.kind == "(":
            self._advance()
            v = self._expr()
            if self.tok.kind != ")":
                if self.tok.kind == "end":
                    raise _err(self.field, f"unbalanced parentheses: '(' at position "
                               f"{t.pos + 1} is never closed")
                raise self._after_operand()
            self._advance()
            return v
        if t.kind == "end":
            raise self._fail("expression ends too early: expected a number, s or '('")
        raise self._fail(f"expected a number, s or '(' but found {t.text!r}")


def parse_tf(text: str, field: str = "tf") -> tuple[np.ndarray, np.ndarray]:
    """Parse a proper rational function of ``s``.

    Parameters
    ----------
    text : str
        E.g. ``"2*(s+0.5)/(s*(s+1)^2)"``, ``"1/(s+1)**3"``, ``"-4.5e-2/(s*(s+0.1))"``.
        At most :data:`MAX_LENGTH` characters; see the module docstring for the grammar.
    field : str
        Name used in error messages.

    Returns
    -------
    num, den : numpy.ndarray
        Coefficients in descending powers of ``s``; ``den`` is monic, leading zeros are
        stripped, ``len(num) <= len(den)`` (proper). Common factors are not cancelled.

    Raises
    ------
    InputError
        Empty or over-long text, unknown characters or names, unbalanced parentheses,
        a bad exponent (not a non-negative integer literal, or above
        :data:`MAX_EXPONENT`), division by the zero polynomial, non-finite numbers or
        coefficients, a degree above :data:`MAX_DEGREE`, nesting deeper than 100
        levels, a numerator that is identically zero, or an improper result.
    """
    if not isinstance(text, str):
        raise InputError(field, "must be a string such as '1/(s*(s+1))'",
                         type(text).__name__)
    if len(text) > MAX_LENGTH:
        raise InputError(field, f"text too long ({len(text)} characters); at most "
                         f"{MAX_LENGTH} are allowed")
    num, den = _Parser(text, field).parse()
    if _is_zero(num):
        raise InputError(field, "the transfer function is identically zero; a nonzero "
                         "numerator is required")
    if _deg(num) > _deg(den):
        raise InputError(field, f"improper transfer function (numerator degree "
                         f"{_deg(num)} > denominator degree {_deg(den)}); only proper "
                         "ones are allowed")
    lead = den[-1]
    num_d = (num / lead)[::-1].copy()
    den_d = (den / lead)[::-1].copy()
    if not (np.all(np.isfinite(num_d)) and np.all(np.isfinite(den_d))):
        raise InputError(field, "coefficients overflow (non-finite) after normalising the "
                         "denominator; use numbers of moderate size")
    return num_d, den_d


def parse_tf_control(text: str, field: str = "tf"):
    """Parse ``text`` (see :func:`parse_tf`) into a continuous
    ``control.TransferFunction``."""
    import control

    num, den = parse_tf(text, field)
    return control.tf(num, den)
