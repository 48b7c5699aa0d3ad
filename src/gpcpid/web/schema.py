"""The ``gpcpid serve`` request's structure and types, as pydantic models.

:func:`read_body` turns the request's bytes into a JSON object (bounded depth, integers of at
most :data:`MAX_INT_DIGITS` digits), :func:`check_request` checks it against
:class:`Request`: every section an object, no unknown key, every value of the right type
(a number is a JSON number or the text typed in a field, finite; an integer an integer; a
choice one of the library's names; a flag ``true``/``false``; a ``design.options`` value of the
type the library's keyword is annotated with). The first bad value raises
:class:`~FieldError` (its dotted path and what is allowed). The *ranges*
are not here: :func:`gpcpid.web.inputs.parse_inputs` applies the library's own checks (the
same as the command line's) to the typed values.
"""

from __future__ import annotations

import inspect
import json
import math
import re
import types
import typing
from collections.abc import Callable
from functools import lru_cache
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    ValidationError,
    ValidationInfo,
    create_model,
)
from pydantic_core import PydanticCustomError

from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.gpc.channel import design_siso
from gpcpid.plant import ACTUATOR_SETS, CONDITIONS
from gpcpid.resources import MAX_NESTING

__all__ = ["ANTI_WINDUP", "BASELINES", "MAX_INT_DIGITS", "MAX_TEXT", "OPTION_BOUNDS",
           "OWN_KEYWORDS", "BigInt", "BodyError", "FieldError", "Request", "check_request",
           "design_params", "option_types", "option_value", "read_body"]

MAX_TEXT = 64
"""Longest text value of a request (a number typed in a field, a choice, an option)."""
MAX_INT_DIGITS = 24
"""Longest integer literal the JSON reader turns into an int (a seed is at most 20 digits);
longer ones become :class:`BigInt`, which every check refuses."""


class BigInt:
    """An integer literal too long to convert (Python refuses beyond 4300 digits, and a
    thousand-digit integer is never a valid horizon or seed)."""

    def __init__(self, text: str) -> None:
        self.digits = len(text.lstrip("+-"))

    def __repr__(self) -> str:
        return f"<a {self.digits}-digit integer>"


class BodyError(Exception):
    """The body is not a JSON object within the bounds (status 400 or 413)."""

    def __init__(self, status: int, field: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.field = field
        self.message = message


_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}:]')


def _too_deep(text: str, limit: int) -> str | None:
    """The dotted key path where ``text`` nests arrays/objects deeper than ``limit``, or None
    (a scan of the tokens: no recursion, linear in the size)."""
    stack: list[list[Any]] = []
    last: str | None = None
    for m in _TOKEN.finditer(text):
        tok = m.group()
        if tok[0] == '"':
            last = tok[1:-1]
        elif tok == ":":
            if stack and stack[-1][0] == "{":
                stack[-1][1] = last
        elif tok in "[{":
            stack.append([tok, None])
            if len(stack) > limit:
                keys = []
                for kind, key in stack[:-1]:
                    if kind != "{" or key is None:
                        break
                    keys.append(key)
                return ".".join(keys) or "body"
        elif stack:
            stack.pop()
    return None


def read_body(raw: bytes) -> dict[str, Any]:
    """The request body as a JSON object.

    Raises
    ------
    BodyError
        400: not UTF-8, not JSON, not an object, or nested deeper than
        :data:`gpcpid.resources.MAX_NESTING` (named by the key path where it happens).
    """
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise BodyError(400, "body", "body: must be a JSON object (UTF-8)") from None
    where = _too_deep(text, MAX_NESTING)
    if where is not None:
        raise BodyError(400, where, f"{where}: arrays and objects nested at most "
                                    f"{MAX_NESTING} deep")
    try:
        data = json.loads(text, parse_int=_parse_int, parse_constant=float) \
            if text.strip() else {}
    except (json.JSONDecodeError, ValueError, RecursionError) as err:
        raise BodyError(400, "body", f"body: must be a JSON object ({err.__class__.__name__})"
                        ) from None
    if not isinstance(data, dict):
        raise BodyError(400, "body", "body: must be a JSON object")
    return data


def _parse_int(text: str) -> int | BigInt:
    return int(text) if len(text) <= MAX_INT_DIGITS else BigInt(text)


BASELINES: dict[str, str] = {
    "zn": "ZN PID, each actuator",
    "zn-pi": "ZN PI, each actuator",
    "zn-split": "ZN PID, each actuator, halved",
    "zn-fin": "ZN PID, fin alone",
    "gpc-paper": "GPC-PID, paper's weights",
    "none": "none",
}
"""Baselines (Ziegler–Nichols: the ultimate-gain rules on each actuator's full-order channel
with its exact delay, :func:`gpcpid.tuning.ziegler_nichols.zn_gains`; ``gpc-paper``: the
GPC-PID with the paper's Tables 3-4 weights, p = 30, m = 6)."""

ANTI_WINDUP = ("design", "back-calculation", "conditional", "none")
"""Anti-windup choices of the page; ``"design"``: the library's own (the design's: conditional
integration with automatic weights, back-calculation with manual weights and for the
Ziegler–Nichols baselines, as ``gpcpid simulate`` without ``controller.anti_windup``)."""


# design keywords the page sets itself (never through design.options)
OWN_KEYWORDS = {"plant", "actuators", "p", "m", "Ts", "R_fin", "R_thruster", "q_integral",
                "kappa", "ms", "weights", "allocation", "num", "den", "delay", "name", "R", "Q",
                "kw"}


class FieldError(Exception):
    """A bad value: ``field`` is the page field (request key path, e.g. ``"design.m"``),
    ``message`` the library's one-line message."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message



@lru_cache(maxsize=1)
def design_params() -> dict[str, inspect.Parameter]:
    out: dict[str, inspect.Parameter] = {}
    for fn in (design_siso, design_autopilot):
        try:  # the annotations as types (the options' checks read them)
            sig = inspect.signature(fn, eval_str=True)
        except (NameError, TypeError, SyntaxError):
            sig = inspect.signature(fn)
        for name, par in sig.parameters.items():
            if par.kind in (par.VAR_KEYWORD, par.VAR_POSITIONAL):
                continue
            out[name] = par
    return out



# ------------------------------------------------------------------ scalar types
def _fail(allowed: str) -> PydanticCustomError:
    return PydanticCustomError("gpcpid", allowed)


def _number(v: Any, *, text_ok: bool = True, inf_text: bool = False) -> Any:
    if isinstance(v, bool) or v is None or isinstance(v, BigInt):
        raise _fail("must be a finite number")
    if isinstance(v, (int, float)):
        if not math.isfinite(v):
            raise _fail("must be a finite number")
        return v
    if isinstance(v, str) and text_ok:
        s = v.strip()
        if len(v) > MAX_TEXT:
            raise _fail(f"must be a number (at most {MAX_TEXT} characters of text)")
        if inf_text and s.lower() == "inf":
            return v
        try:
            x = float(s)
        except ValueError:
            raise _fail("must be a finite number") from None
        if not math.isfinite(x):
            raise _fail("must be a finite number" + (" (or inf for none)" if inf_text else ""))
        return v
    raise _fail("must be a finite number" + (" or its text" if text_ok else ""))


_INT_TEXT = re.compile(rf"^\s*[+-]?\d{{1,{MAX_INT_DIGITS}}}\s*$")


def _integer(v: Any) -> Any:
    if isinstance(v, bool) or v is None or isinstance(v, BigInt):
        raise _fail("must be an integer")
    if isinstance(v, int) or (isinstance(v, float) and math.isfinite(v)):
        return v  # (a fraction is refused by the library's range check, which names the range)
    if isinstance(v, str) and _INT_TEXT.match(v):
        return v
    raise _fail("must be an integer")


def _optional(check: Callable[[Any], Any], blank: bool = False) -> Callable[[Any], Any]:
    def f(v: Any) -> Any:
        if v is None or (blank and isinstance(v, str) and not v.strip()):
            return v
        return check(v)
    return f


def _text(v: Any) -> Any:
    if not isinstance(v, str):
        raise _fail("must be a string")
    if len(v) > MAX_TEXT:
        raise _fail(f"must be at most {MAX_TEXT} characters")
    return v


def _flag(v: Any) -> Any:
    if not isinstance(v, bool):
        raise _fail("must be true or false")
    return v


def _choice(allowed: tuple[Any, ...], nullable: bool = False) -> Callable[[Any], Any]:
    def f(v: Any) -> Any:
        if (v is None and nullable) or (isinstance(v, str) and v in allowed):
            return v
        raise _fail(f"must be one of {list(allowed)}" + (" or null" if nullable else ""))
    return f


def _t(check: Callable[[Any], Any]) -> Any:
    return Annotated[Any, AfterValidator(check)]


Num = _t(_optional(_number))
NumBlank = _t(_optional(_number, blank=True))
Limit = _t(_optional(lambda v: _number(v, inf_text=True)))
Int = _t(_optional(_integer))
Flag = _t(_optional(_flag))
Text = _t(_optional(_text))


def Choice(*allowed: Any, nullable: bool = False) -> Any:
    return _t(_optional(_choice(tuple(allowed), nullable)))


def _condition(v: Any, info: ValidationInfo) -> Any:
    """``plant.condition``: one of the paper's conditions, or of the vehicle's points when the
    page runs on a vehicle file (the validation context's ``conditions``)."""
    names = tuple((info.context or {}).get("conditions") or CONDITIONS)
    if v is None or (isinstance(v, str) and v in names):
        return v
    raise _fail(f"must be one of {list(names)}")


Condition = Annotated[Any, AfterValidator(_condition)]


class _Base(BaseModel):
    # every field optional here: the values' defaults are gpcpid.web.inputs.DEFAULTS
    model_config = ConfigDict(extra="forbid", frozen=True)


class ActuatorReq(_Base):
    limit: Limit = None
    delay: Num = None


class PhysicalReq(_Base):
    qbar: Num = None
    S: Num = None
    d: Num = None
    V: Num = None
    Ixx: Num = None
    Cl_omega: Num = None
    Cl_delta_a: Num = None
    arm: Num = None
    force_gain: Num = None
    altitude: NumBlank = None  # (only with gpcpid serve --vehicle: the vehicle's altitude)


class PlantReq(_Base):
    mode: Choice("preset", "custom", "physical") = None
    condition: Condition = None
    A1: Num = None
    A2: Num = None
    KA3: Num = None
    physical: PhysicalReq | None = None
    fin: ActuatorReq | None = None
    thruster: ActuatorReq | None = None


class DesignReq(_Base):
    actuators: Choice(*ACTUATOR_SETS) = None
    p: Int = None
    m: Int = None
    Ts: Num = None
    weights: Choice("auto", "manual", nullable=True) = None
    ms: Num = None
    R_fin: Num = None
    R_thruster: Num = None
    q_integral: NumBlank = None
    kappa: NumBlank = None
    allocation: Text = None
    options: dict[str, Any] | None = None


class ControllerReq(_Base):
    anti_windup: Choice(*ANTI_WINDUP) = None


class BaselineReq(_Base):
    method: Choice(*BASELINES) = None


class ScenarioReq(_Base):
    step: Num = None
    duration: Num = None
    limits: Flag = None
    disturbance: Flag = None
    noise_var: Num = None
    seed: Int = None
    uncertainty: Flag = None


class Request(_Base):
    """The whole request (:mod:`gpcpid.web.inputs`' docstring); every key optional."""

    client: Text = None
    seq: Int = None
    plant: PlantReq | None = None
    design: DesignReq | None = None
    controller: ControllerReq | None = None
    baseline: BaselineReq | None = None
    scenario: ScenarioReq | None = None


# ------------------------------------------------------------------ design.options
def _annotation_check(ann: Any) -> Callable[[Any], Any] | None:
    """A check of a JSON value against a library keyword's annotation (None: a type the page
    cannot send, e.g. a matrix or an object)."""
    origin = typing.get_origin(ann)
    if ann is type(None):
        return lambda v: v if v is None else _raise("must be null")
    if ann is bool:
        return _flag
    if ann is int:
        return _integer_strict
    if ann is float:
        return lambda v: _number(v, text_ok=False)
    if ann is str:
        return _text
    if origin is Literal:
        return _choice(typing.get_args(ann))
    if origin in (Union, types.UnionType):
        parts = [_annotation_check(a) for a in typing.get_args(ann)]
        if any(p is None for p in parts):
            return None
        return _union(parts, ann)  # type: ignore[arg-type]
    if origin is tuple:
        args = typing.get_args(ann)
        if not args or (len(args) == 2 and args[1] is Ellipsis):
            return None
        items = [_annotation_check(a) for a in args]
        if any(c is None for c in items):
            return None
        return _tuple(items)  # type: ignore[arg-type]
    return None


def _raise(allowed: str) -> Any:
    raise _fail(allowed)


def _integer_strict(v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail("must be an integer")
    return v


def _union(parts: list[Callable[[Any], Any]], ann: Any) -> Callable[[Any], Any]:
    allowed = _describe(ann)

    def f(v: Any) -> Any:
        for p in parts:
            try:
                return p(v)
            except PydanticCustomError:
                continue
        raise _fail(f"must be {allowed}")
    return f


def _tuple(items: list[Callable[[Any], Any]]) -> Callable[[Any], Any]:
    def f(v: Any) -> Any:
        if not isinstance(v, (list, tuple)) or len(v) != len(items):
            raise _fail(f"must be a list of {len(items)} values")
        return tuple(c(x) for c, x in zip(items, v, strict=True))
    return f


def _describe(ann: Any) -> str:
    origin = typing.get_origin(ann)
    if ann is type(None):
        return "null"
    if origin in (Union, types.UnionType):
        return " or ".join(_describe(a) for a in typing.get_args(ann))
    if origin is Literal:
        return f"one of {list(typing.get_args(ann))}"
    if origin is tuple:
        return f"a list of {len(typing.get_args(ann))} numbers"
    return {bool: "true or false", int: "an integer", float: "a finite number",
            str: "a string"}.get(ann, str(ann))


OPTION_BOUNDS: dict[str, tuple[float, float, bool, str]] = {
    "mt": (1.0, math.inf, False, "Mt >= 1 for every loop with integral action"),
    "w_max": (0.0, math.inf, False, "a frequency [rad/s]"),
    "setpoint_weight": (0.0, 1.0, True, "b in kp (b r - y)"),
}
"""Ranges of the numeric ``design.options`` that ``design_autopilot`` takes without a range
check of its own (it checks only that they are finite; the command line does not offer them):
``(lo, hi, closed, why)``, ``lo < x < hi`` (``lo <= x <= hi`` when closed). These are facts of
the quantities, not tunings; they belong in :mod:`gpcpid.gpc.spec` beside the keywords' other
checks, and are applied here until they are there."""


def _bounded(name: str, check: Callable[[Any], Any]) -> Callable[[Any], Any]:
    lo, hi, closed, why = OPTION_BOUNDS[name]

    def f(v: Any) -> Any:
        v = check(v)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            ok = lo <= v <= hi if closed else lo < v < hi
            if not ok:
                rng = (f"in [{lo:g}, {hi:g}]" if closed else
                       f"> {lo:g}" if math.isinf(hi) else f"in ({lo:g}, {hi:g})")
                raise _fail(f"must be a finite number {rng} ({why})")
        return v
    return f


@lru_cache(maxsize=1)
def option_types() -> dict[str, Callable[[Any], Any]]:
    """``design.options`` the page may pass: the library design's keywords (of
    :func:`design_params`) the page does not set itself, each with the check
    of its annotation; keywords of a type a JSON value cannot be are left out."""
    out: dict[str, Callable[[Any], Any]] = {}
    for name, par in design_params().items():
        if name in OWN_KEYWORDS:
            continue
        ann = par.annotation
        if ann is inspect.Parameter.empty:
            d = par.default
            ann = type(d) if isinstance(d, (bool, int, float, str)) else None
        chk = None if ann is None else _annotation_check(ann)
        if chk is not None:
            out[name] = _bounded(name, chk) if name in OPTION_BOUNDS else chk
    return out


@lru_cache(maxsize=1)
def _options_model() -> type[BaseModel]:
    fields: dict[str, Any] = {k: (_t(c), None) for k, c in option_types().items()}
    return create_model("DesignOptions", __base__=_Base, **fields)


# ------------------------------------------------------------------ errors
def _loc(err: dict[str, Any]) -> str:
    return ".".join(str(x) for x in err.get("loc", ())) or "request"


def _allowed_keys(loc: tuple[Any, ...]) -> list[str]:
    model: Any = Request
    for part in loc:
        f = model.model_fields.get(part) if hasattr(model, "model_fields") else None
        if f is None:
            return []
        ann = f.annotation
        model = next((a for a in typing.get_args(ann) if isinstance(a, type)
                      and issubclass(a, BaseModel)), ann)
        if part == "options":
            model = _options_model()
    return sorted(model.model_fields) if hasattr(model, "model_fields") else []


def _message(err: dict[str, Any]) -> tuple[str, str]:
    loc = tuple(err.get("loc", ()))
    field = _loc(err)
    name = str(loc[-1]) if loc else "request"
    typ = err.get("type", "")
    got = err.get("input")
    if typ == "extra_forbidden":
        allowed = _allowed_keys(loc[:-1])
        what = "unknown design option" if loc[:2] == ("design", "options") else "unknown key"
        return field, f"{name}: {what}; allowed: {allowed}"
    if typ in ("model_type", "dict_type", "model_attributes_type"):
        return field, f"{field}: must be a JSON object"
    allowed = err.get("msg", "invalid")
    if typ != "gpcpid":
        allowed = allowed.replace("Input should be", "must be")
    if isinstance(got, (dict, list)):
        shown = json.dumps(got, default=repr)
        got = shown if len(shown) <= 60 else f"{type(got).__name__} of {len(got)} items"
    return field, str(InputError(name, allowed, got))


def check_request(data: dict[str, Any], conditions: tuple[str, ...] | None = None) -> None:
    """Check a request's structure and types (module docstring); ``conditions``: the names
    ``plant.condition`` may take (default: the paper's conditions; a vehicle's points).

    Raises
    ------
    FieldError
        The first bad value: its dotted path and ``"<key>: <allowed> (got <value>)"``.
    """
    try:
        req = Request.model_validate(
            data, context={"conditions": conditions} if conditions else None)
    except ValidationError as e:
        raise FieldError(*_message(e.errors()[0])) from None
    opts = req.design.options if req.design is not None else None
    if opts is not None:
        try:
            _options_model().model_validate(opts)
        except ValidationError as e:
            err = dict(e.errors()[0])
            err["loc"] = ("design", "options", *err.get("loc", ()))
            raise FieldError(*_message(err)) from None


def option_value(name: str, value: Any) -> Any:
    """An option's value as the library takes it (a JSON list of a tuple keyword becomes a
    tuple); ``value`` has passed :func:`check_request`."""
    return option_types()[name](value)
