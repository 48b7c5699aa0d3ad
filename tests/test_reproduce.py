"""`gpcpid reproduce`: a reduced run end to end (every experiment, every file, every claim)."""

import csv
import json
import re

import pytest

from gpcpid.cli import main
from gpcpid.errors import InputError
from gpcpid.report import (
    CLAIM_KEYS,
    EXPERIMENTS,
    FIGURES,
    ReproduceOptions,
    expected_files,
    parse_only,
    reproduce,
)


def _cli(*args):
    with pytest.raises(SystemExit) as e:
        main(list(args), standalone_mode=True)
    return e.value.code or 0


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "out"
    code = _cli("reproduce", "--out", str(out), "--duration", "6", "--no-sensitivity",
                "--quiet")
    assert code == 0
    return out


def test_every_file_is_written(reduced):
    files = expected_files()
    assert len(files) == 3 + 3 * sum(len(v) for v in FIGURES.values())
    for rel in files:
        p = reduced / rel
        assert p.is_file() and p.stat().st_size > 0, rel
    # nothing else at the top level, no staging directories left beside it
    assert {p.name for p in reduced.iterdir()} == {"claims.json", "report.html", "report.md",
                                                    "figures"}
    assert not [p for p in reduced.parent.iterdir() if p.name.startswith(".out.")]


def test_claims_one_per_experiment_with_all_keys(reduced):
    claims = json.loads((reduced / "claims.json").read_text())
    assert [c["id"] for c in claims] == list(EXPERIMENTS) == [f"E{i}" for i in range(1, 9)]
    for c in claims:
        assert tuple(c) == CLAIM_KEYS
        assert isinstance(c["claim"], str) and c["claim"]
        assert isinstance(c["note"], str) and c["note"]
        assert c["holds"] in (True, False, None)
        assert isinstance(c["paper"], dict) and isinstance(c["measured"], dict)
        # the paper's numbers are measured under the same names
        assert set(c["paper"]) <= set(c["measured"]), c["id"]
    by = {c["id"]: c for c in claims}
    assert by["E2"]["paper"]["energy_thruster"] == 1.0145
    assert by["E2"]["paper"]["energy_fin"] == 0.8171
    assert by["E3"]["paper"] == {"energy_thruster_at_R_thruster_250": 0.8315,
                                 "energy_fin_at_R_fin_125": 0.7702,
                                 "energy_decreases_with_R": True}
    assert by["E4"]["paper"]["energy_thruster_at_R_thruster_10000"] == 0.4231
    # ZN comparisons carry both controllers' numbers
    for key in ("iae_after_disturbance_gpc", "iae_after_disturbance_zn"):
        assert key in by["E6"]["measured"]
    for key in ("tracking_error_variance_gpc", "tracking_error_variance_zn"):
        assert key in by["E7"]["measured"]
    for key in ("overshoot_pct_spread_A1_gpc", "overshoot_pct_spread_A1_zn",
                "settling_time_s_spread_A2_gpc", "settling_time_s_spread_A2_zn"):
        assert key in by["E8"]["measured"]


def test_reports_are_complete_and_self_contained(reduced):
    md = (reduced / "report.md").read_text()
    html = (reduced / "report.html").read_text()
    names = [n for v in FIGURES.values() for n in v]
    for n in names:
        assert f"figures/{n}.png" in md
    assert html.count("data:image/png;base64,") == len(names)
    assert not re.search(r"(src|href)=\"(https?:|//|figures/)", html)  # opens offline
    for eid in EXPERIMENTS:
        assert f"| {eid} |" in md
        assert f"<td>{eid}</td>" in html
    assert "Assumptions" in md and "noise_variance" in md and "zn_mode" in md
    assert _unbalanced_tags(html) == []
    assert "1.0145" in md and "0.8171" in md


def _unbalanced_tags(text):
    from html.parser import HTMLParser

    class _P(HTMLParser):
        def __init__(self):
            super().__init__()
            self.stack, self.bad = [], []

        def handle_starttag(self, tag, attrs):
            if tag not in ("img", "meta", "br"):
                self.stack.append(tag)

        def handle_endtag(self, tag):
            if self.stack and self.stack[-1] == tag:
                self.stack.pop()
            else:
                self.bad.append(tag)

    p = _P()
    p.feed(text)
    return p.bad + p.stack


def test_csv_behind_every_figure(reduced):
    for n in (n for v in FIGURES.values() for n in v):
        with open(reduced / "figures" / f"{n}.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        assert len(rows) > 1 and all(h for h in rows[0]), n
    with open(reduced / "figures" / "fig06_e2_commands.csv", newline="") as fh:
        head = next(csv.reader(fh))
    assert head[0] == "time [s]"
    assert any("limit" in h for h in head)  # the actuator limits are in the data too


def test_only_subset_and_replace(tmp_path):
    out = tmp_path / "sub"
    claims = reproduce(out, only="e6,E1", options=ReproduceOptions(duration=4,
                                                                   sensitivity=False))
    assert [c.id for c in claims] == ["E1", "E6"]
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert figs == sorted(f"{n}.{x}" for e in ("E1", "E6") for n in FIGURES[e]
                          for x in ("png", "svg", "csv"))
    # a second run replaces the previous output
    reproduce(out, only="E1", options=ReproduceOptions(duration=4, sensitivity=False))
    assert len(json.loads((out / "claims.json").read_text())) == 1


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / "bad"
    assert _cli("reproduce", "--out", str(out), "--only", "E1,E9") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.match(r"gpcpid: error: (--)?only:", err[0])
    assert not out.exists()
    assert _cli("reproduce", "--out", str(out), "--zn-mode", "nope") == 2
    assert re.search(r"zn[-_]mode", capsys.readouterr().err)
    with pytest.raises(InputError):
        parse_only("E0")
    with pytest.raises(InputError):
        ReproduceOptions(noise_variance=-1)
    with pytest.raises(InputError):
        ReproduceOptions(energy="joules")


def test_refuses_foreign_nonempty_directory(tmp_path):
    (tmp_path / "keep.txt").write_text("mine")
    with pytest.raises(InputError, match="out"):
        reproduce(tmp_path, only="E1", options=ReproduceOptions(duration=2))
    assert (tmp_path / "keep.txt").read_text() == "mine"


def test_defaults_are_the_documented_open_points():
    o = ReproduceOptions()
    assert (o.duration, o.reference_deg, o.reference_time) == (200.0, 20.0, 0.0)
    assert (o.p, o.m, o.p_compare, o.m_compare) == (30, 6, 30, 6)
    assert (o.noise_variance, o.noise_entry) == (0.09, "sensor")
    assert (o.disturbance_time, o.disturbance_fin, o.disturbance_thruster) == (100.0, 1.0, 0.3)
    assert (o.uncertainty, o.zn_mode, o.energy) == (0.3, "both", "integral")
    assert (o.weights, o.allocation, o.ms, o.zn_reference_model) == ("auto", None, 1.6, False)
    assert o.at(100.0) == 100.0
    assert ReproduceOptions(duration=20).at(100.0) == 10.0


# ---- the new default design, robustness beside every comparison, sensitivity rows ----


def test_gpc_is_the_default_design_and_manual_is_the_papers_loop():
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.plant import condition
    from gpcpid.report.experiments import design_for

    plant = condition("high")
    opt = ReproduceOptions(duration=6, sensitivity=False)
    d = design_for(plant, opt, ("fin", "thruster"), p=30, m=6)
    ref = design_autopilot(plant, "both", p=30, m=6)  # what `gpcpid design` gives
    assert (d.allocation, d.integral, d.tuning.weights) == ("joint", "fin", "auto")
    assert d.reference_model == ref.reference_model and d.reference_model is not None
    for ch in ("fin", "thruster"):
        assert d.channels[ch].gains == ref.channels[ch].gains
    man = design_for(plant, opt.replace(weights="manual"), ("fin", "thruster"), p=30, m=6)
    assert (man.allocation, man.integral, man.reference_model) == ("independent", "separate",
                                                                   None)
    assert {ch: cd.R for ch, cd in man.channels.items()} == {"fin": 125.0, "thruster": 250.0}
    assert all(cd.setpoint_weight == 1.0 for cd in man.channels.values())


def test_zn_ms_agrees_with_an_independent_frequency_response():
    """The report's Ms of the ZN pair (LoopModel) against |1/(1+L)| from margins.py's own
    exact-ZOH plant response (another code path), on a dense grid."""
    import control
    import numpy as np

    from gpcpid.analysis.freqresp import controller_response, plant_frequency_response
    from gpcpid.plant import condition
    from gpcpid.report.experiments import zn_controller

    plant = condition("high")
    opt = ReproduceOptions(duration=6, sensitivity=False)
    zn = zn_controller(plant, opt)
    rob = zn.robustness(plant)
    w = np.geomspace(0.05, np.pi / opt.Ts, 40000)
    L = np.zeros_like(w, dtype=complex)
    for ch, (num, den) in zn.tfs:
        G, delay = plant.channel(ch)
        L += controller_response(control.tf(num, den, opt.Ts), opt.Ts, w) * \
            plant_frequency_response(G, delay, opt.Ts, w)
    ms_ref = float(np.max(np.abs(1.0 / (1.0 + L))))
    assert rob["stable"] and abs(rob["ms"] - ms_ref) <= 2e-3 * ms_ref
    assert 1.0 < rob["ms"] < 5.0 and rob["phase_margin_deg"] > 0


def test_comparison_tables_show_ms_and_margins(reduced):
    md = (reduced / "report.md").read_text()
    claims = {c["id"]: c for c in json.loads((reduced / "claims.json").read_text())}
    for eid in ("E5", "E6", "E7", "E8"):
        m = claims[eid]["measured"]
        for k in ("ms", "mt", "gain_margin_db", "phase_margin_deg", "delay_margin_s"):
            assert f"{k}_gpc" in m and f"{k}_zn" in m, (eid, k)
        assert m["ms_gpc"] <= 1.6 * 1.02  # the Ms target of the automatic weights
        assert m["zn_reference_model"] is False  # textbook ZN by default
    assert md.count("| Ms (loop broken at the sensor) |") >= 4
    assert md.count("| reference model | on | off (raw reference) |") >= 4
    assert "Reference model:" in md


def test_time_optimal_bound_marked_on_e2_and_e5(reduced):
    from gpcpid.analysis.time_optimal import time_optimal
    from gpcpid.plant import condition

    t_opt = time_optimal(condition("high"), 20.0, ("fin", "thruster")).time_s
    claims = {c["id"]: c for c in json.loads((reduced / "claims.json").read_text())}
    for name, eid in (("fig05_e2_roll", "E2"), ("fig07_e5_tracking", "E5")):
        with open(reduced / "figures" / f"{name}.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        col = [i for i, h in enumerate(rows[0]) if "time-optimal bound" in h]
        assert len(col) == 1, name
        assert abs(float(rows[1][col[0]]) - t_opt) < 1e-6 * t_opt
        assert abs(claims[eid]["measured"]["time_optimal_s"] - t_opt) < 1e-5 * t_opt  # 6 digits
        assert any("reference model" in h for h in rows[0])  # what the GPC-PID sees


def test_sensitivity_rows_manual_weights_allocation_and_zn_reference_model(tmp_path):
    out = tmp_path / "sens"
    (c5,) = reproduce(out, only="E5", options=ReproduceOptions(duration=6))
    by = c5.measured
    assert set(by["holds_by_weights"]) == {"auto", "manual"}
    assert set(by["holds_by_allocation"]) == {"joint", "independent"}
    assert set(by["holds_by_zn_reference_model"]) == {"false", "true"}
    assert set(by["holds_by_zn_mode"]) == {"both", "fin", "split"}
    md = (out / "report.md").read_text()
    for row in ("| weights=manual |", "| allocation=independent |",
                "| zn_reference_model=true |", "| anti_windup=none |"):
        assert row in md, row
    assert "Ms GPC-PID | Ms ZN-PID" in md


def test_new_option_errors(tmp_path, capsys):
    out = tmp_path / "bad"
    assert _cli("reproduce", "--out", str(out), "--weights", "clever") == 2
    assert "weights" in capsys.readouterr().err
    assert _cli("reproduce", "--out", str(out), "--ms", "0.9") == 2
    assert re.match(r"gpcpid: error: (--)?ms:", capsys.readouterr().err)
    assert not out.exists()
    with pytest.raises(InputError, match="allocation"):
        ReproduceOptions(allocation="both")
    with pytest.raises(InputError, match="move_weight_sweep"):
        ReproduceOptions(move_weight_sweep=(0.0,))


def test_claims_table_is_readable(reduced):
    """The claims table holds id, claim, paper, measured, verdict and a one-line reason; the
    long note moves to the claim's own section (a list), the numbers beside its figure."""
    from html.parser import HTMLParser

    from gpcpid.report.claims import REASON_CHARS

    claims = json.loads((reduced / "claims.json").read_text())
    for c in claims:
        assert "\n" not in c["reason"] and 0 < len(c["reason"]) <= REASON_CHARS, c["id"]
    md = (reduced / "report.md").read_text()
    assert "| id | claim | paper | measured | verdict | reason |" in md

    class _Tables(HTMLParser):
        def __init__(self):
            super().__init__()
            self.tables, self.cell = [], None

        def handle_starttag(self, tag, attrs):
            if tag == "table":
                self.tables.append([])
            elif tag == "tr":
                self.tables[-1].append([])
            elif tag in ("td", "th"):
                self.cell = ""

        def handle_data(self, data):
            if self.cell is not None:
                self.cell += data

        def handle_endtag(self, tag):
            if tag in ("td", "th"):
                self.tables[-1][-1].append(self.cell)
                self.cell = None

    p = _Tables()
    p.feed((reduced / "report.html").read_text())
    (claims_tab,) = [t for t in p.tables if t and t[0][:1] == ["id"]]
    assert claims_tab[0] == ["id", "claim", "paper", "measured", "verdict", "reason"]
    assert [r[0] for r in claims_tab[1:]] == [c["id"] for c in claims]
    for row, c in zip(claims_tab[1:], claims, strict=True):
        assert row[5] == c["reason"] and len(row[5]) <= REASON_CHARS
        assert row[4] in ("holds", "does not hold", "not checkable")
        assert max(len(x) for x in row) < 400  # no cell of hundreds of words
    html = (reduced / "report.html").read_text()
    assert html.count('<div class="side">') >= 8  # the paper's numbers beside a figure
    assert html.count('<ul class="note">') == 8
