"""Session-wide builds of the bundled lab drive: each made once per test run.

* ``lab_generate``: ``recgen generate --variant all`` (commands/test_generate,
  verify/test_verify_lab);
* ``lab_generate_vectors``: the same with ``--test-vectors`` (firmware/test_cmake,
  firmware/test_cross, through :func:`cinfra.shared_filter_dirs`, which shares the same artefact);
* ``lab_f32``: ``recgen generate --variant f32`` of the lab drive, no test vectors
  (commands/test_check, firmware/test_cmake_package);
* ``lab_design``: ``recgen design`` of the bundled lab drive, its summary on stdout and
  its progress lines on stderr (commands/test_design, core/test_progress);
* ``lab_build``: two ``recgen build`` runs (commands/test_build, sheet/test_render_browser): the
  first into ``first/lab``, the second into a folder that already holds a
  copy of the first with a hand-edited ``sheet.md`` (a build folder is
  replaced whole); their verify.json is ``lab_report``, the one full
  verification of the lab drive (gcc and clang, 1e5 samples per kind) that
  verify/test_verify_lab reads.

:func:`_shared.once` makes each once per run across pytest-xdist workers; the tests
that read the lab builds share one xdist group (:func:`_shared.build_group`), so they
run on one worker while the others carry on.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import pytest
from _shared import build_group, once

from recgen.cli import main
from recgen.io.resources import example_config


def _generate(root: Path, *extra: str) -> dict:
    out = root / "lab_15hp"
    status = main(
        ["generate", str(example_config("lab_15hp")), "--variant", "all", *extra, "-o", str(out)]
    )
    assert status == 0, f"recgen generate exited {status}"
    return {"path": str(out)}


@pytest.fixture(scope="session")
def lab_generate(tmp_path_factory) -> Path:
    """``recgen generate --variant all`` of the bundled lab drive (read-only: copy to edit)."""
    return Path(once(tmp_path_factory, "lab-generate", _generate)["path"])


@pytest.fixture(scope="session")
def lab_generate_vectors(tmp_path_factory) -> Path:
    """``recgen generate --variant all --test-vectors`` of the lab drive (read-only)."""
    return Path(
        once(tmp_path_factory, "lab-generate-vectors", lambda r: _generate(r, "--test-vectors"))[
            "path"
        ]
    )


def _f32(root: Path) -> dict:
    out = root / "fw"
    # commands/test_check's drive file
    lab = Path(__file__).resolve().parent.parent / "examples" / "lab_15hp.toml"
    status = main(["generate", str(lab), "--variant", "f32", "-o", str(out)])
    assert status == 0, f"recgen generate exited {status}"
    return {"path": str(out)}


@pytest.fixture(scope="session")
def lab_f32(tmp_path_factory) -> Path:
    """The lab's f32 folder, no test vectors (read-only: copy to edit)."""
    return Path(once(tmp_path_factory, "lab-f32", _f32)["path"])


def _design(root: Path) -> dict:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["design"])
    return {"rc": rc, "out": out.getvalue(), "err": err.getvalue()}


@pytest.fixture(scope="session")
def lab_design(tmp_path_factory) -> dict:
    """``recgen design`` (no CONFIG: the bundled lab drive): exit status, stdout, stderr."""
    return once(tmp_path_factory, "lab-design", _design)


def _two_builds(root: Path) -> dict:
    from _callcount import counting  # what the first build designs and quantises (core/test_record)

    first = root / "first" / "lab"
    with counting() as calls:
        rc_first = main(["build", "-o", str(first)])
    second = root / "elsewhere" / "lab-again"
    shutil.copytree(first, second)
    (second / "sheet.md").write_text("edited by hand\n")
    with contextlib.redirect_stdout(io.StringIO()) as stdout:  # --json: build.json + where
        rc_second = main(["build", "-o", str(second), "--json"])
    (root / "second.json").write_text(stdout.getvalue())
    return {
        "first": str(first),
        "rc_first": rc_first,
        "calls": {label: dict(counts) for label, counts in calls.items()},
        "second": str(second),
        "rc_second": rc_second,
        "root": str(root),
    }


@pytest.fixture(scope="session")
def lab_build(tmp_path_factory) -> dict:
    """The two lab builds of this test run: paths and exit statuses (read-only folders)."""
    if shutil.which("gcc") is None and shutil.which("clang") is None:
        pytest.skip("gcc/clang not found: install gcc or clang")
    return once(tmp_path_factory, "lab-build", _two_builds)


@pytest.fixture(scope="session")
def lab_report(lab_build) -> dict:
    """The first lab build's verify.json: every variant, gcc and clang, 1e5 samples per kind."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    return json.loads((Path(lab_build["first"]) / "verify.json").read_text())


def pytest_collection_modifyitems(config, items):
    """Tests that share an artefact run on one worker, so it is made once, not per worker.

    The lab builds (``lab_build``, ``lab_report``) form one group; a module's tests that
    use one of its module-scoped fixtures (a fleet build, a sampled design) form the
    module's group: xdist would otherwise split them and each worker make the fixture.
    """
    lab = build_group("lab_15hp")
    for item in items:
        if {"lab_build", "lab_report"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(lab)
        elif item.get_closest_marker("xdist_group") is None and _uses_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(f"module-{item.module.__name__}"))


def _uses_module_fixture(item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(defs and defs[-1].scope == "module" for defs in info.name2fixturedefs.values())
