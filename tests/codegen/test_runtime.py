"""The committed C runtime is the rendering of its template (recgen.codegen.runtime).

c_runtime/recgen_runtime.h is kept for CMake and copied into every output
folder; its float blocks come from one Jinja macro per float format of the
registry, so the two must not drift apart.
"""

from __future__ import annotations

from recgen.codegen import runtime_files
from recgen.codegen.runtime import render_runtime
from recgen.core.formats import OWN_FORMATS


def test_committed_runtime_equals_rendered() -> None:
    committed = runtime_files()["recgen_runtime.h"]
    assert render_runtime() == committed, (
        "c_runtime/recgen_runtime.h differs from templates/recgen_runtime.h.j2: "
        "run `PYTHONPATH=. python -m recgen.codegen.runtime` and review the diff"
    )


def test_every_format_finds_its_helpers() -> None:
    text = render_runtime()
    for f in OWN_FORMATS:
        assert f.runtime is not None
        for helper in (f.runtime.section, f.runtime.steady, f.runtime.input, f.runtime.clamp):
            assert f"{helper}(" in text, f"{f.name}: {helper} missing from the runtime"
        if f.runtime_guard:
            assert f"#ifndef {f.runtime_guard}\n" in text
