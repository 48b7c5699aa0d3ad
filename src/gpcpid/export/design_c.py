"""The C of one design: its controllers exactly as the simulator runs them, and its reference
model (templates ``design_interface.h``, ``design_autopilot.c``, ``reference_*``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gpcpid.control.pid import DiscretePid
from gpcpid.control.reference_model import ReferenceModel, smoothing_filter
from gpcpid.errors import InputError
from gpcpid.export.artifact import (
    FILES,
    FORMAT,
    MODES,
    CExport,
    channel_starts,
    design_hash,
    header,
    mode_of,
    package_version,
    pid_record,
    replay_harness,
    step_calls,
    top_lines,
    with_selftest,
)
from gpcpid.export.literals import c_number, c_real, params_initializer
from gpcpid.export.templates import blocks, render, template
from gpcpid.plant.roll import CHANNELS, RollPlant

__all__ = ["controllers_for", "design_export", "reference_model_for"]

_PARAMETERS_LINE = "Parameters (as the simulator runs them; gpcpid.control.pid.DiscretePid):"


def controllers_for(design: Any, *, plant: Any = None, limits: bool = True
                    ) -> dict[str, DiscretePid]:
    """The controllers the simulator runs for ``design`` (an ``AutopilotDesign`` or a mapping
    of :class:`DiscretePid`): :func:`gpcpid.sim.simulate.resolve_controllers`, with each actuator's
    limit of ``plant`` (by default the design's plant) applied as the simulator applies it
    (``limits=False``: no saturation and no rate limit, as ``gpcpid simulate --no-limits``)."""
    # deferred: the simulator loads numba and scipy (seconds); a schedule export does not
    from gpcpid.sim.simulate import _effective_pid as effective_pid
    from gpcpid.sim.simulate import resolve_controllers  # deferred: as above

    ctl = resolve_controllers(design)
    plant = getattr(design, "plant", None) if plant is None else plant
    if not isinstance(plant, RollPlant):
        raise InputError("plant", "a RollPlant is needed for the actuator limits")
    return {ch: effective_pid(pid, plant, ch, limits) for ch, pid in ctl.items()}


def reference_model_for(design: Any) -> Any:
    """The reference model the simulator runs with ``design`` (its ``reference_model`` when
    it is a :class:`gpcpid.control.reference_model.ReferenceModel`, else None), as
    ``simulate(plant, design)`` takes it."""
    rm = getattr(design, "reference_model", None)
    return rm if isinstance(rm, ReferenceModel) else None


def _reference_model_c(rm: Any, Ts: float) -> tuple[str, dict[str, Any]]:
    """C of the reference model (:func:`gpcpid.control.reference_model.reference_step` and the
    smoothing filter of :func:`gpcpid.control.reference_model.shape_reference`, operation for
    operation) and its canonical record."""
    rec: dict[str, Any] = {"kind": "time-optimal", "accel": float(rm.accel),
                           "omega": None if rm.omega is None else float(rm.omega)}
    smoothing = ""
    output = template("reference_output_raw.c")
    if rm.omega is not None:
        ad, bd = smoothing_filter(float(rm.omega), float(Ts))
        rec["Ad"] = [[float(v) for v in row] for row in ad]
        rec["Bd"] = [float(v) for v in bd]
        smoothing = render("reference_smoothing.c", omega=repr(float(rm.omega)),
                           ad00=c_real(ad[0, 0]), ad01=c_real(ad[0, 1]),
                           ad10=c_real(ad[1, 0]), ad11=c_real(ad[1, 1]),
                           bd0=c_real(bd[0]), bd1=c_real(bd[1]))
        output = template("reference_output_smoothed.c")
    text = render("reference_model.c", accel=c_real(rm.accel), ts=c_real(Ts),
                  smoothing_filter=smoothing, output=output)
    return text, rec


def _reference_model_lines(rm_rec: Mapping[str, Any]) -> list[str]:
    """The header comment's paragraph on the reference model."""
    om = rm_rec["omega"]
    return ["Reference model (gpcpid.control.reference_model): the controllers see the "
            "trajectory "
            "r_c of a time-optimal, acceleration-bounded model (Han's fhan) driven by "
            f"the raw reference r: accel = {rm_rec['accel']!r} deg/s^2, smoothing "
            + ("none" if om is None else f"omega^2/(s + omega)^2 with omega = {om!r} "
               "rad/s") + "; it starts at rest at the sensor reading y0.", ""]


def _resolved(controllers: Mapping[str, DiscretePid], reference_model: Any
              ) -> tuple[dict[str, DiscretePid], float]:
    if reference_model is not None and not isinstance(reference_model, ReferenceModel):
        raise InputError("reference_model", "must be a ReferenceModel or None",
                         type(reference_model).__name__)
    # deferred: the simulator loads numba and scipy (seconds); a schedule export does not
    from gpcpid.sim.simulate import resolve_controllers

    pids = resolve_controllers(dict(controllers))
    Ts_set = {pid.Ts for pid in pids.values()}
    if len(Ts_set) != 1:
        raise InputError("controllers", "all controllers must share one Ts", sorted(Ts_set))
    return pids, Ts_set.pop()


def design_export(controllers: Mapping[str, DiscretePid], *, reference_model: Any = None,
                  info: Mapping[str, Any] | None = None) -> CExport:
    """Generate the C of one design.

    Parameters
    ----------
    controllers : mapping ``{"fin": DiscretePid, "thruster": DiscretePid}``
        The controllers exactly as they run (limits applied: see :func:`controllers_for`);
        an actuator left out is not used (command 0). Pair mode as in the simulator: both
        channels in use and one with ``overflow > 0``.
    reference_model : :class:`gpcpid.control.reference_model.ReferenceModel`, optional
        The autopilot's reference model (the design's, see :func:`reference_model_for`): the
        controllers then see its trajectory, started at rest at the initial sensor reading,
        as the simulator does.
    info : mapping, optional
        Design settings recorded in the header (condition, horizons, weights, ...).
    """
    pids, Ts = _resolved(controllers, reference_model)
    chans = tuple(ch for ch in CHANNELS if ch in pids)
    recs = {ch: pid_record(pids[ch]) for ch in chans}
    mode = mode_of(chans, {ch: pids[ch].overflow > 0 for ch in chans})
    record: dict[str, Any] = {"format": FORMAT, "kind": "design", "mode": mode,
                              "Ts": float(Ts), "channels": recs}
    rm_c, rm_rec = ("", None) if reference_model is None else _reference_model_c(
        reference_model, Ts)
    if rm_rec is not None:
        record["reference_model"] = rm_rec
    h = design_hash(record)
    version = package_version()
    info = dict(info or {})
    rm = rm_rec is not None

    interface = render(
        "design_interface.h", version=version, hash=h, ts=c_number(Ts), mode=str(MODES[mode]),
        uses_fin=str(int("fin" in chans)), uses_thruster=str(int("thruster" in chans)),
        reference_model=str(int(rm)),
        reference_model_state=template("reference_model_state.h") if rm else "",
        parameter_declarations="\n".join(
            f"/* the {ch} channel's parameters */\n"
            f"extern const gpcpid_pid_params gpcpid_{ch}_params;" for ch in chans),
        r0_note=(" (unused: the\n * reference model starts at rest at y0). */" if rm
                 else ". */"))
    top = top_lines("one design", version, h, mode, info,
                    {ch: recs.get(ch) for ch in CHANNELS})
    if rm_rec is not None:
        i = top.index(_PARAMETERS_LINE)
        top[i:i] = _reference_model_lines(rm_rec)

    derr = {ch: int(recs[ch]["derivative_on"] == "error") for ch in chans}
    src = render(
        "design_autopilot.c", version=version, hash=h, prelude=template("prelude.c"),
        parameters="\n".join(f"const gpcpid_pid_params gpcpid_{ch}_params = "
                             f"{params_initializer(recs[ch])};" for ch in chans),
        pid_core=template("pid_core.c"),
        channel_update=template("pair_update.c" if mode != "independent" else "pid_update.c"),
        channel_init=template("channel_init.c"), reference_model=blocks(rm_c),
        reference_model_start=template("reference_model_start.c") if rm else "",
        channel_starts=channel_starts(derr, r0="y0" if rm else "r0"),
        reference_model_call=template("reference_model_call.c") if rm else "",
        update=step_calls(mode, chans, "&gpcpid_fin_params", "&gpcpid_thruster_params",
                          "rc" if rm else "r"))
    harness = replay_harness("gpcpid_step(&st, (gpcpid_real)r, (gpcpid_real)y)", ())
    files = {FILES[0]: header(top, interface), FILES[1]: src, FILES[2]: harness}
    return with_selftest(CExport(files=files, hash=h, mode=mode, channels=chans,
                                 controllers=dict(pids), reference_model=reference_model,
                                 info=info), Ts)
