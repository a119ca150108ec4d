"""``recgen build -o DIR`` refuses a folder recgen did not write before any work (issue 27)."""

from __future__ import annotations

from recgen.cli import main


def test_foreign_output_folder_refused_before_loading(tmp_path, capsys):
    target = tmp_path / "mine"
    target.mkdir()
    (target / "notes.txt").write_text("the user's own file\n", encoding="utf-8")
    assert main(["build", "-o", str(target)]) == 2
    err = capsys.readouterr().err
    assert "load and validate" not in err  # stage 1 never started
    assert str(target) in err or "mine" in err
    assert (target / "notes.txt").read_text(encoding="utf-8") == "the user's own file\n"
    assert sorted(p.name for p in target.iterdir()) == ["notes.txt"]
