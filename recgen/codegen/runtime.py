"""``recgen_runtime.h`` from its template: the per-type float blocks written once.

The header's DF2T helpers are one Jinja macro (``templates/recgen_runtime.h.j2``)
instantiated for every float format of :mod:`recgen.core.formats`, so a new float
format gets its runtime block from its registry entry. ``c_runtime/`` keeps
the rendered header (CMake installs it, :func:`~recgen.codegen.runtime_files`
copies it); tests/codegen/test_runtime.py checks that it equals the rendering.
Regenerate after editing the template::

    PYTHONPATH=. python -m recgen.codegen.runtime
"""

from __future__ import annotations

from recgen.codegen.emit import RUNTIME_FILES, environment
from recgen.core.formats import OWN_FORMATS
from recgen.io.resources import c_runtime_dir

__all__ = ["RUNTIME_TEMPLATE", "render_runtime", "write_runtime"]

#: The template the runtime header is rendered from.
RUNTIME_TEMPLATE = "recgen_runtime.h.j2"


def render_runtime() -> str:
    """The text of ``recgen_runtime.h``: fixed-point helpers, then one block per float format."""
    floats = [f for f in OWN_FORMATS if f.arithmetic == "df2t" and f.runtime is not None]
    return environment().get_template(RUNTIME_TEMPLATE).render(float_formats=floats)


def write_runtime() -> str:
    """Write :func:`render_runtime` over ``c_runtime/recgen_runtime.h``; return its path."""
    path = c_runtime_dir() / RUNTIME_FILES[0]
    path.write_text(render_runtime(), encoding="utf-8", newline="\n")
    return str(path)


if __name__ == "__main__":
    print(write_runtime())
