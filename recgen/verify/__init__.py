"""Verification of the generated C: cffi build, stimuli, checks and the report.

:mod:`~recgen.verify.build` compiles a generated directory with gcc or clang
under the strict flags and loads it in-process; :mod:`recgen.stimuli`
makes the test signals; :mod:`~recgen.verify.checks` measures errors,
frequency response, limit cycles and steady initialisation;
:mod:`~recgen.verify.filter_checks` is one function per check of a filter, each
returning a :class:`~recgen.verify.results.Check`; :mod:`~recgen.verify.run`
runs them over a folder and :mod:`~recgen.verify.report` renders the result.
"""

from recgen.verify.build import BuildError, CompiledFilter, FilterApi, compile_filters
from recgen.verify.checks import error_stats, fr_errors, limit_cycle, sine_fit_response

__all__ = [
    "BuildError",
    "CompiledFilter",
    "FilterApi",
    "compile_filters",
    "error_stats",
    "fr_errors",
    "limit_cycle",
    "sine_fit_response",
]
