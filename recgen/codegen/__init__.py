"""C generation: Jinja templates plus the hand-written runtime (see :mod:`recgen.codegen.emit`)."""

from recgen.codegen.emit import (
    RUNTIME_FILES,
    c_literal,
    environment,
    manifest,
    render_filter,
    runtime_files,
)

__all__ = [
    "RUNTIME_FILES",
    "c_literal",
    "environment",
    "manifest",
    "render_filter",
    "runtime_files",
]
