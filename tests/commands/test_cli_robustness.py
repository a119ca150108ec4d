"""The CLI used wrongly, as a user would: a clear message, the right exit status, nothing written.

One table of cases, each a setup that builds the situation under a fresh
folder (the current directory during the run) and returns the command line.
Every case runs in-process through :func:`recgen.cli.main` (an escaping
exception fails the test) and asserts: the exit status (2 bad input, 1 a
failed check), every expected fragment of stderr (the field or path, and the
fix), no "Traceback", and the folder byte for byte as it was before the run
(nothing half-written, earlier output untouched). A sample also runs as real
``python -m recgen`` processes, started together to share the start-up time.

The only C work is one f64 folder generated per session (under a path with
spaces and non-ASCII letters) and copied for the verify cases.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from cinfra import require

from recgen.cli import main
from recgen.core.names import VARIANTS
from recgen.io.resources import example_config
from recgen.pipeline import parse_variants

LAB = example_config("lab_15hp").read_text(encoding="utf-8")
LAB_NAME = 'name = "lab_15hp"'
#: What recgen generate writes into a single-variant folder of the lab drive.
LAB_FILES = {
    "lab_15hp_notch.c",
    "lab_15hp_notch.h",
    "lab_15hp_rec.c",
    "lab_15hp_rec.h",
    "manifest.json",
    "recgen_runtime.h",
}


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for a folder): the state to compare."""
    out: dict[str, bytes | None] = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        out[rel] = None if p.is_dir() else p.read_bytes()
    return out


def _write(path: Path, data: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        path.write_text(data, encoding="utf-8")
    else:
        path.write_bytes(data)
    return path


@pytest.fixture(scope="session")
def generated(tmp_path_factory) -> Path:
    """One f64 folder of the lab drive, generated from a config under a non-ASCII, spaced path."""
    root = tmp_path_factory.mktemp("gen") / "spä ce" / "Ünï cødé"
    cfg = _write(root / "drïve 1.toml", LAB)
    out = root / "öut dir"
    assert main(["generate", str(cfg), "--variant", "f64", "-o", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == LAB_FILES
    return out


def _copy(generated: Path, root: Path, edit: Callable[[dict], None] | None = None) -> Path:
    """A copy of the generated folder under ``root``, its manifest changed by ``edit``."""
    dst = root / "v"
    shutil.copytree(generated, dst)
    if edit is not None:
        m = json.loads((dst / "manifest.json").read_text())
        edit(m)
        (dst / "manifest.json").write_text(json.dumps(m))
    return dst


# --------------------------------------------------------------------------- setups
# Each takes (root, generated) and returns argv; root is empty and is the cwd.


def _cfg(root: Path, text: str = LAB, name: str = "drive.toml") -> str:
    return str(_write(root / name, text))


def _name(n: str) -> Callable:
    return lambda r, g: ["inspect", _cfg(r, LAB.replace(LAB_NAME, f'name = "{n}"', 1))]


def _out_file(cmd: list[str], flag_value: Callable[[Path], str]) -> Callable:
    """``cmd`` with ``-o`` at an existing regular file ``afile`` (or a path built on it)."""

    def setup(r: Path, g: Path) -> list[str]:
        _write(r / "afile", "user data\n")
        return [*cmd, _cfg(r), "-o", flag_value(r)]

    return setup


def _foreign(cmd: list[str]) -> Callable:
    def setup(r: Path, g: Path) -> list[str]:
        _write(r / "mine" / "notes.txt", "keep me\n")
        return [*cmd, _cfg(r), "-o", str(r / "mine")]

    return setup


def _web_app(cmd: list[str]) -> Callable:
    """A user's folder that happens to hold another program's manifest.json."""

    def setup(r: Path, g: Path) -> list[str]:
        _write(r / "app" / "manifest.json", '{"name": "my app", "icons": []}\n')
        _write(r / "app" / "index.html", "<html></html>\n")
        return [*cmd, _cfg(r), "-o", str(r / "app")]

    return setup


def _dot(cmd: list[str]) -> Callable:
    """``-o .`` in an otherwise empty current directory (it would be accepted as 'empty')."""

    def setup(r: Path, g: Path) -> list[str]:
        return [*cmd, "-o", "."]

    return setup


def _verify_edit(edit: Callable[[dict], None]) -> Callable:
    return lambda r, g: ["verify", str(_copy(g, r, edit)), "--samples", "1000", "--cc", "gcc"]


def _verify_files(change: Callable[[Path], None]) -> Callable:
    def setup(r: Path, g: Path) -> list[str]:
        d = _copy(g, r)
        change(d)
        return ["verify", str(d), "--samples", "1000", "--cc", "gcc"]

    return setup


def _abi(d: Path) -> None:
    h = d / "recgen_runtime.h"
    text = h.read_text()
    start = text.index("#define RECGEN_RUNTIME_ABI ")
    end = text.index("\n", start)
    h.write_text(text[:start] + "#define RECGEN_RUNTIME_ABI 999" + text[end:])


GEN = ["generate", "--variant", "f64"]
BUILD = ["build", "--variant", "f64"]

# (id, setup, exit status, stderr fragments: "{root}" is the case folder)
CASES = [
    # --- the drive file
    (
        "config-missing",
        lambda r, g: ["inspect", str(r / "nope.toml")],
        2,
        ["nope.toml", "no such file", "give the path of a drive .toml file"],
    ),
    (
        "config-directory",
        lambda r, g: ["design", str(r)],
        2,
        ["is a directory", "give the path of a drive .toml file"],
    ),
    (
        "config-binary",
        lambda r, g: ["inspect", str(_write(r / "x.toml", bytes(range(256)) * 4))],
        2,
        ["x.toml", "not a text file", "give the path"],
    ),
    (
        "config-latin1",
        lambda r, g: ["inspect", str(_write(r / "x.toml", b'[drive]\nname="caf\xe9"'))],
        2,
        ["x.toml", "not UTF-8", "save the drive file as UTF-8"],
    ),
    (
        "config-device",
        lambda r, g: ["inspect", "/dev/zero"],
        2,
        ["/dev/zero", "not a regular file"],
    ),
    (
        "config-toml-syntax",
        lambda r, g: ["inspect", _cfg(r, '[drive]\nname = "x"\nfoo = \n')],
        2,
        ["drive.toml", "not valid TOML", "line 3", "fix the syntax"],
    ),
    (
        "config-empty",
        lambda r, g: ["inspect", _cfg(r, "")],
        2,
        ["4 problems", "[drive]: missing section: add it", "[speed_regulator]: missing section"],
    ),
    (
        "config-only-drive",
        lambda r, g: ["generate", "--variant", "f64", _cfg(r, '[drive]\nname = "x"\n')],
        2,
        ["3 problems", "[mechanics]: missing section: add it", "motor_inertia"],
    ),
    (
        "config-name-too-long",
        lambda r, g: ["inspect", "c" * 5000],
        2,
        ["cannot read: File name too long", "give the path"],
    ),
    # --- drive names that would make bad C
    ("name-keyword", _name("for"), 2, ['[drive] name = "for"', "C keyword", "choose another"]),
    ("name-int", _name("int"), 2, ['[drive] name = "int"', "C keyword"]),
    ("name-main", _name("main"), 2, ['[drive] name = "main"', "main"]),
    ("name-runtime-prefix", _name("recgen_mill"), 2, ['name = "recgen_mill"', "'recgen'"]),
    ("name-trailing-underscore", _name("mill_"), 2, ['name = "mill_"', "mill__rec", "'__'"]),
    ("name-leading-underscore", _name("_mill"), 2, ['name = "_mill"', "_MILL_REC_H", "letter"]),
    ("name-underscore", _name("_"), 2, ['name = "_"', "start with a letter"]),
    ("name-double-underscore", _name("mill__a"), 2, ['name = "mill__a"', "'__'"]),
    ("name-digit-first", _name("15hp"), 2, ['name = "15hp"', "C identifier"]),
    ("name-dash", _name("lab-15"), 2, ['name = "lab-15"', "C identifier"]),
    ("name-non-ascii", _name("mühle"), 2, ['name = "mühle"', "C identifier"]),
    ("name-too-long", _name("m" * 35), 2, ["at most 34 characters", "_notch must fit in 40"]),
    # --- -o: an existing regular file, a path under one, a foreign folder, the cwd
    (
        "generate-o-file",
        _out_file(GEN, lambda r: str(r / "afile")),
        2,
        ["{root}/afile", "is a file", "choose another -o DIR"],
    ),
    (
        "generate-o-under-file",
        _out_file(GEN, lambda r: str(r / "afile" / "sub")),
        2,
        ["{root}/afile is a file, not a folder", "-o DIR"],
    ),
    (
        "generate-o-foreign",
        _foreign(GEN),
        2,
        ["{root}/mine", "not written by recgen", "move your own files out of it"],
    ),
    (
        "generate-o-web-app",
        _web_app(GEN),
        2,
        ["{root}/app", "not written by recgen", "not a recgen manifest"],
    ),
    ("generate-o-dot", _dot(GEN), 2, ["{root}", "current directory", "sub-folder"]),
    ("generate-o-parent", lambda r, g: [*GEN, "-o", ".."], 2, ["current directory"]),
    ("generate-o-empty", lambda r, g: [*GEN, "-o", ""], 2, ["current directory", "-o DIR"]),
    (
        "build-o-file",
        _out_file(BUILD, lambda r: str(r / "afile")),
        2,
        ["{root}/afile", "is a file", "-o DIR"],
    ),
    (
        "build-o-under-file",
        _out_file(BUILD, lambda r: str(r / "afile" / "sub")),
        2,
        ["afile is a file, not a folder"],
    ),
    ("build-o-foreign", _foreign(BUILD), 2, ["{root}/mine", "not written by recgen"]),
    ("build-o-dot", _dot(BUILD), 2, ["current directory", "sub-folder"]),
    (
        "design-o-user-file",
        _out_file(["design"], lambda r: str(r / "afile")),
        2,
        ["-o", "afile", "not written by recgen", "choose another file name"],
    ),
    (
        "design-o-config-itself",
        lambda r, g: ["design", _cfg(r), "-o", str(r / "drive.toml")],
        2,
        ["drive.toml", "not written by recgen"],
    ),
    (
        "design-o-under-file",
        _out_file(["design"], lambda r: str(r / "afile" / "d.json")),
        2,
        ["afile is a file, not a folder", "choose another file"],
    ),
    (
        "design-o-missing-folder",
        lambda r, g: ["design", "-o", str(r / "no" / "d.json")],
        2,
        ["does not exist", "create the folder"],
    ),
    ("design-o-dot", lambda r, g: ["design", "-o", "."], 2, ["is a directory", "design.json"]),
    ("design-o-empty", lambda r, g: ["design", "-o", ""], 2, ["-o is empty"]),
    (
        "generate-o-name-too-long",
        lambda r, g: [*GEN, "-o", "o" * 300],
        2,
        ["cannot use this path (File name too long)", "choose another -o DIR"],
    ),
    (
        "design-o-name-too-long",
        lambda r, g: ["design", "-o", "o" * 300],
        2,
        ["cannot use this path (File name too long)"],
    ),
    (
        "build-o-name-too-long",
        lambda r, g: [*BUILD, "-o", "o" * 300 + "/x"],
        2,
        ["cannot use this path (File name too long)"],
    ),
    # --- --variant
    (
        "variant-unknown",
        lambda r, g: ["generate", "--variant", "q7"],
        2,
        ["--variant 'q7'", "f64, f32, q31, q15, cmsis_q31, cmsis_q15, cmsis_f32, cmsis or all"],
    ),
    (
        "variant-empty-item",
        lambda r, g: ["generate", "--variant", "f64,,q15"],
        2,
        ["--variant ''", "f64, f32, q31, q15"],
    ),
    ("variant-missing", lambda r, g: ["generate"], 2, ["--variant is required", "f64"]),
    (
        "build-variant-unknown",
        lambda r, g: ["build", "--variant", "float"],
        2,
        ["--variant 'float'", "q15"],
    ),
    # --- recgen verify
    (
        "verify-missing-dir",
        lambda r, g: ["verify", str(r / "gone")],
        2,
        ["{root}/gone", "does not exist", "recgen generate"],
    ),
    (
        "verify-name-too-long",
        lambda r, g: ["verify", "d" * 300],
        2,
        ["cannot use this path (File name too long)", "recgen generate"],
    ),
    (
        "verify-empty-dir",
        lambda r, g: ["verify", str(r)],
        2,
        ["holds no manifest.json", "pass a folder written by recgen generate"],
    ),
    (
        "verify-no-manifest",
        _verify_files(lambda d: (d / "manifest.json").unlink()),
        2,
        ["holds no manifest.json"],
    ),
    (
        "verify-manifest-not-json",
        _verify_files(lambda d: _write(d / "manifest.json", "{oops")),
        2,
        ["manifest.json: not valid JSON", "regenerate the folder"],
    ),
    (
        "verify-manifest-binary",
        _verify_files(lambda d: _write(d / "manifest.json", b"\xff\xfe")),
        2,
        ["manifest.json: not UTF-8"],
    ),
    (
        "verify-future-version",
        _verify_edit(lambda m: m.update(recgen_version="99.0.0")),
        2,
        ["recgen 99.0.0, newer than this recgen", "regenerate the folder"],
    ),
    (
        "verify-future-schema",
        _verify_edit(lambda m: [f["implementation"].update(schema=99) for f in m["filters"]]),
        2,
        ["implementation.schema = 99", "the recgen that wrote it"],
    ),
    ("verify-other-abi", _verify_files(_abi), 2, ["RECGEN_RUNTIME_ABI 999", "runtime ABI"]),
    (
        "verify-no-variant",
        _verify_edit(lambda m: m.pop("variant")),
        2,
        ["variant = None is unknown", "f64, f32, q31, q15"],
    ),
    ("verify-bad-variant", _verify_edit(lambda m: m.update(variant="q7")), 2, ["'q7'"]),
    ("verify-no-filters", _verify_edit(lambda m: m.update(filters=[])), 2, ["nothing to verify"]),
    (
        "verify-filters-not-list",
        _verify_edit(lambda m: m.update(filters="x")),
        2,
        ["filters is empty or not a list"],
    ),
    (
        "verify-filter-without-keys",
        _verify_edit(lambda m: m["filters"][0].pop("source")),
        2,
        ["filters[0] lacks source"],
    ),
    (
        "verify-escaping-file",
        _verify_edit(lambda m: m["files"].update({"../../x.c": "0" * 64})),
        2,
        ["'../../x.c'", "not a file name inside the folder"],
    ),
    (
        "verify-corrupt-zpk",
        _verify_edit(lambda m: m["filters"][1].update(discrete={"poles": 1})),
        2,
        ["filters[1] (lab_15hp_notch) cannot be read"],
    ),
    (
        "verify-samples-few",
        lambda r, g: ["verify", str(g), "--samples", "10"],
        2,
        ["--samples 10 is too few"],
    ),
    (
        "verify-samples-many",
        lambda r, g: ["verify", str(g), "--samples", "10000000000"],
        2,
        ["is too many", "at most"],
    ),
    # a failed check, not bad input: exit 1 naming the file
    (
        "verify-source-modified",
        _verify_files(
            lambda d: _write(
                d / "lab_15hp_rec.c", (d / "lab_15hp_rec.c").read_text() + "/* edited */\n"
            )
        ),
        1,
        [],
    ),
    ("verify-source-missing", _verify_files(lambda d: (d / "lab_15hp_notch.c").unlink()), 1, []),
]
#: stdout fragments of the exit-1 cases (the report goes to stdout).
STDOUT = {
    "verify-source-modified": [
        "files: lab_15hp_rec.c differs from its manifest: regenerate or restore",
        "FAIL",
    ],
    "verify-source-missing": ["files: lab_15hp_notch.c is missing", "FAIL"],
}


def test_table_covers_the_brief():
    """At least 50 cases, and every command appears."""
    assert len(CASES) >= 50
    assert len({c[0] for c in CASES}) == len(CASES)
    firsts = {c[0].split("-")[0] for c in CASES}
    assert {"config", "name", "generate", "build", "design", "verify", "variant"} <= firsts


def _needs_gcc(case: str) -> None:
    if case.startswith("verify-source"):
        require("gcc")


@pytest.mark.parametrize(("case", "setup", "status", "needles"), CASES, ids=[c[0] for c in CASES])
def test_case(case, setup, status, needles, generated, tmp_path, monkeypatch, capsys):
    """Exit status, the message (field/path and fix), no traceback, the folder as it was."""
    _needs_gcc(case)
    root = tmp_path / "case"
    root.mkdir()
    monkeypatch.chdir(root)
    argv = setup(root, generated)
    before = _tree(root)
    assert main(argv) == status
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    for needle in needles:
        assert needle.replace("{root}", str(root)) in err, (needle, err)
    for needle in STDOUT.get(case, []):
        assert needle in out, (needle, out)
    if status == 2:
        assert f"recgen {argv[0]}: error: " in err, err
    assert _tree(root) == before, "the run changed the folder"


def test_readonly_output_folder(tmp_path, monkeypatch, capsys):
    """-o inside a read-only folder: exit 2 before any work for all three writers, nothing made.

    Root ignores permission bits, so there the read-only folder is simulated by
    making :func:`os.access` deny writing into it.
    """
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() == 0:
        print("running as root: read-only folder simulated through os.access")
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, m, **k: Path(p) != ro and real(p, m, **k))
    else:
        ro.chmod(0o555)
    try:
        for argv in (
            [*GEN, "-o", str(ro / "lab")],
            [*BUILD, "-o", str(ro / "lab")],
            ["design", "-o", str(ro / "design.json")],
        ):
            assert main(argv) == 2
            err = capsys.readouterr().err
            assert str(ro) in err and "not writable" in err and "-o" in err, err
            assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_write_failure_after_work_is_exit_2_and_leaves_old_output(tmp_path, monkeypatch, capsys):
    """A folder that turns read-only during the run: exit 2, the earlier output untouched."""
    import tempfile

    out = tmp_path / "lab"
    _old_output(out)
    before = _tree(tmp_path)

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkdtemp", denied)
    assert main([*GEN, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"output directory {out} is not writable (Permission denied)" in err
    assert _tree(tmp_path) == before


def test_no_compiler_build_and_verify(generated, tmp_path, monkeypatch, capsys):
    """Without gcc and clang: exit 2 (the machine lacks a tool, the design is not at fault),
    saying what to install; build stops before any work and writes nothing.
    """
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.setenv("CC", str(empty / "cc"))
    out = tmp_path / "lab"
    assert main([*BUILD, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no C compiler found (gcc or clang on PATH)" in err and "apt-get install" in err
    assert "recgen build [" not in err  # no stage ran
    assert not out.exists()
    assert main(["verify", str(generated), "--samples", "1000"]) == 2
    assert "no C compiler found" in capsys.readouterr().err
    assert main(["verify", str(generated), "--cc", "clang", "--samples", "1000"]) == 2
    err = capsys.readouterr().err
    assert "--cc clang: clang is not on PATH" in err and "install it" in err


def _old_output(out: Path) -> None:
    """An earlier recgen generate folder (replaceable): a manifest listing its one file."""
    _write(out / "old.c", "int old;\n")
    files = {"old.c": hashlib.sha256(b"int old;\n").hexdigest()}
    _write(out / "manifest.json", json.dumps({"recgen_version": "0.1.0", "files": files}))


def _debris(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".tmp-" in p.name or ".old-" in p.name)


def test_interrupt_while_writing_keeps_the_old_output(tmp_path, monkeypatch, capsys):
    """KeyboardInterrupt half-way through writing the files: exit 130, the earlier output
    folder byte for byte as it was, no temporary folder left beside it.
    """
    out = tmp_path / "lab"
    _old_output(out)
    before = _tree(tmp_path)
    real = Path.write_bytes
    calls = []

    def interrupted(self, data):
        calls.append(self.name)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", interrupted)
    assert main([*GEN, "-o", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert len(calls) == 3
    assert _tree(tmp_path) == before
    assert _debris(tmp_path) == []


def test_interrupted_build_leaves_no_output(tmp_path, monkeypatch, capsys):
    """KeyboardInterrupt during the design stage of a build: exit 130, no output folder."""
    from recgen.stages import build

    def interrupted(drive, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(build, "design_drive", interrupted)
    out = tmp_path / "deep" / "lab"
    assert main([*BUILD, "-o", str(out)]) == 130
    err = capsys.readouterr().err
    assert "(failed)" in err and "interrupted" in err
    assert list(tmp_path.iterdir()) == []


def test_second_run_replaces_atomically(generated, tmp_path, capsys):
    """A second generate into the same -o replaces the whole folder (no stale files, no debris):
    f64 then q15 leaves exactly the q15 files, whose manifest says q15.
    """
    out = tmp_path / "ünï out"
    shutil.copytree(generated, out)
    stale = b"/* a file the earlier run wrote, the new one does not */\n"
    _write(out / "stale.c", stale)
    m = json.loads((out / "manifest.json").read_text())
    m["files"]["stale.c"] = hashlib.sha256(stale).hexdigest()
    (out / "manifest.json").write_text(json.dumps(m))
    cfg = _write(tmp_path / "drïve.toml", LAB)
    assert main(["generate", str(cfg), "--variant", "q15", "-o", str(out)]) == 0
    capsys.readouterr()
    assert {p.name for p in out.iterdir()} == LAB_FILES
    assert json.loads((out / "manifest.json").read_text())["variant"] == "q15"
    assert "int16_t" in (out / "lab_15hp_rec.h").read_text()
    assert _debris(tmp_path) == []


def test_verify_under_unicode_and_spaces_passes(generated, capsys):
    """The session folder (spaces, non-ASCII) compiles and passes every check: exit 0."""
    require("gcc")
    assert main(["verify", str(generated), "--cc", "gcc", "--samples", "1000"]) == 0
    assert "PASS: 2 of 2 filters" in capsys.readouterr().out


def test_byte_order_mark_is_accepted(tmp_path, capsys):
    """A drive file saved with a UTF-8 byte-order mark (Windows editors) reads as without one."""
    plain = _write(tmp_path / "plain.toml", LAB)
    bom = _write(tmp_path / "bom.toml", b"\xef\xbb\xbf" + LAB.encode("utf-8"))
    assert main(["inspect", "--json", str(plain)]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(["inspect", "--json", str(bom)]) == 0
    b = json.loads(capsys.readouterr().out)
    assert a == b and a["drive"] == "lab_15hp"


def test_duplicate_variants_collapse_in_canonical_order():
    """--variant repeated or listed twice (any case) means each variant once, in VARIANTS order."""
    assert parse_variants(["f64", "F64", "f64,f64"]) == ("f64",)
    assert parse_variants(["q15", "f64", "q15"]) == ("f64", "q15")
    assert parse_variants(["all", "q31"]) == VARIANTS


SUBPROCESS = [
    ([], 2, ["usage: recgen", "COMMAND"]),
    (["inspect", "nope.toml"], 2, ["nope.toml: no such file"]),
    (["inspect", "bad.toml"], 2, ["bad.toml: not valid TOML", "line 2"]),
    (["generate", "--variant", "q7"], 2, ["--variant 'q7' is unknown"]),
    (["build", "--variant", "f64", "-o", "."], 2, ["current directory"]),
]


def test_subprocesses_exit_codes_and_no_traceback(tmp_path):
    """``python -m recgen ...`` as real processes: exit status, message, no traceback;
    plus build with PATH and CC pointing nowhere (no compiler: exit 2, nothing written).
    """
    _write(tmp_path / "bad.toml", "[drive]\nname = = 1\n")
    nowhere = tmp_path / "nowhere"
    nowhere.mkdir()
    env = dict(os.environ, PATH=str(nowhere), CC=str(nowhere / "cc"))
    runs = [(argv, status, needles, None) for argv, status, needles in SUBPROCESS]
    runs.append(
        (["build", "--variant", "f64", "-o", "nb"], 2, ["no C compiler found", "install"], env)
    )
    procs = []
    for argv, status, needles, e in runs:
        proc = subprocess.Popen(
            [sys.executable, "-m", "recgen", *argv],
            cwd=tmp_path,
            env=e,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        procs.append((argv, status, needles, proc))
    for argv, status, needles, proc in procs:
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == status, (argv, err)
        assert "Traceback" not in err, err
        for needle in needles:
            assert needle in err, (argv, needle, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "nowhere"]
