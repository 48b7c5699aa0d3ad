"""The output rule checks the kind of an entry, not only its name (issue 21's data loss: a
directory named ``trace.csv`` holding a user's file was replaced, i.e. deleted, by
``gpcpid simulate``). An entry with an output's name but another kind is foreign: the command
refuses the directory (one line, exit 2) and the user's file survives."""

from __future__ import annotations

import os

import pytest

from gpcpid.cli import main


def _run(args, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    return e.value.code, capsys.readouterr().err


@pytest.mark.parametrize("name", ["trace.csv", "roll.png"])
def test_a_directory_named_like_an_output_is_foreign(tmp_path, capsys, name):
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    (out / name / "mine.txt").write_text("precious")
    code, err = _run(["simulate", "--duration", "1", "--out", str(out)], capsys)
    assert code == 2 and err.count("\n") == 1 and "--out" in err and name in err
    assert (out / name / "mine.txt").read_text() == "precious"
    assert sorted(os.listdir(out)) == [name]


def test_a_link_named_like_an_output_is_foreign(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "elsewhere.csv"
    target.write_text("precious")
    (out / "trace.csv").symlink_to(target)
    code, err = _run(["simulate", "--duration", "1", "--out", str(out)], capsys)
    assert code == 2 and "trace.csv" in err
    assert target.read_text() == "precious" and (out / "trace.csv").is_symlink()


def test_an_output_directory_holding_a_subdirectory_is_foreign(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "figures" / "mine").mkdir(parents=True)
    (out / "figures" / "mine" / "notes.txt").write_text("precious")
    code, err = _run(["reproduce", "--only", "E1", "--duration", "5", "--out", str(out)],
                     capsys)
    assert code == 2 and "figures" in err
    assert (out / "figures" / "mine" / "notes.txt").read_text() == "precious"


def test_a_previous_output_is_still_replaced(tmp_path, capsys):
    out = tmp_path / "out"
    sc = tmp_path / "gains.toml"  # explicit gains: the output rule without two design searches
    sc.write_text("[controller.gains.fin]\nkp = 2.0\nki = 0.2\nkd = 1.5\n"
                  "[controller.gains.thruster]\nkp = 2.0\nki = 0.2\nkd = 2.5\n")
    for _ in range(2):
        main(["simulate", str(sc), "--duration", "1", "--out", str(out)])  # success returns
    assert sorted(os.listdir(out)) == ["design.json", "metrics.json", "roll.png", "trace.csv"]
