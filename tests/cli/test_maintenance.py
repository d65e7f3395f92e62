"""graspbench build-assets, object-sheet, ycb-assets, bench: the project's maintenance commands."""

from __future__ import annotations

from graspbench.cli import main


def test_object_sheet_draws_the_seeded_set(tmp_path, capsys):
    out = tmp_path / "sheet.png"
    assert main(["object-sheet", "--n", "2", "--seed", "3", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and str(out) in capsys.readouterr().out


def test_bad_input_is_one_line(capsys):
    assert main(["bench", "--only", "everything"]) == 2
    assert main(["object-sheet", "--n", "0"]) == 2
    assert main(["ycb-assets"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 3 and all(ln.startswith("graspbench") for ln in err), err


def test_every_maintenance_command_has_help(capsys):
    for cmd in ("build-assets", "object-sheet", "ycb-assets", "bench"):
        assert main([cmd, "--help"]) == 0
        assert "usage: graspbench " + cmd in capsys.readouterr().out
