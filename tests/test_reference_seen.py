"""``reference_seen``: the reference the controllers see (the reference model's trajectory), in
the result and as a ``trace.csv`` column; the CSV reference format in ``--help``."""

from __future__ import annotations

import numpy as np
import pandas as pd
from click.testing import CliRunner

from gpcpid.cli import main
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.plant import condition
from gpcpid.sim.signals import TableReference
from gpcpid.sim.simulate import simulate

Ts = 0.01
CTL = {"fin": DiscretePid(PidGains(kp=2.0, ki=0.2, kd=1.5, tf=0.01), Ts),
       "thruster": DiscretePid(PidGains(kp=1.0, ki=0.05, kd=0.8, tf=0.01), Ts)}
OLD_COLUMNS = ["t", "reference", "roll", "roll_rate", "roll_measured", "u_fin", "u_thruster",
               "act_fin", "act_thruster", "d_fin", "d_thruster", "m_dis", "error"]


def test_reference_seen_is_what_the_controllers_see():
    """Feeding the model's trajectory as the raw reference, without a model, reproduces the
    run sample for sample (an independent check that the controllers saw exactly it)."""
    plant = condition("high")
    rm = ReferenceModel(accel=40.0)
    res = simulate(plant, CTL, duration=5.0, reference="step:20", reference_model=rm)
    seen = res.reference_seen[0]
    assert seen.shape == res.t.shape and not np.array_equal(seen, res.signal("reference")[0])
    # the time-optimal model: from rest at 0, monotone and without overshoot (to its
    # discretisation's 1e-3 deg), acceleration <= accel
    assert seen[0] == 0.0 and np.all(np.diff(seen) >= -1e-3) and seen.max() <= 20.0 + 1e-3
    assert np.max(np.abs(np.diff(seen, 2))) <= 40.0 * Ts**2 * (1 + 1e-9)
    again = simulate(plant, CTL, duration=5.0, reference_model=False,
                     reference=TableReference(tuple(res.t), tuple(seen)))
    np.testing.assert_array_equal(again.signal("roll")[0], res.signal("roll")[0])
    np.testing.assert_array_equal(again.reference_seen[0], seen)


def test_without_a_model_the_controllers_see_the_reference():
    res = simulate(condition("high"), CTL, duration=1.0, reference="square:5:0.4")
    np.testing.assert_array_equal(res.reference_seen[0], res.signal("reference")[0])
    df = res.to_dataframe()
    np.testing.assert_array_equal(df["reference_seen"], df["reference"])


def test_trace_csv_gains_reference_seen_without_renaming(tmp_path):
    out = tmp_path / "run"
    main(["simulate", "--condition", "high", "--duration", "3", "--out", str(out)])
    df = pd.read_csv(out / "trace.csv")
    assert list(df.columns) == [*OLD_COLUMNS, "reference_seen"]
    seen = df["reference_seen"].to_numpy()
    # the design's reference model shapes the 20-deg step: it starts from the sensor reading
    assert seen[0] == 0.0 and np.all(np.diff(seen) >= -1e-3) and seen.max() <= 20.0 + 1e-3
    assert np.max(np.abs(seen - df["reference"].to_numpy())) > 1.0


def test_simulate_help_documents_the_csv_reference():
    text = CliRunner().invoke(main, ["simulate", "--help"], terminal_width=200).output
    flat = " ".join(text.split())
    assert "csv:PATH" in flat and "'t'" in flat and "'reference'" in flat
    assert "strictly increasing" in flat and "reference_seen" in flat
