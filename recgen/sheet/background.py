"""The sheet's design plots, drawn in a background thread while the C compiles.

``recgen build`` spends most of its verify stage waiting for gcc and clang:
child processes, during which the interpreter holds no lock. The plots that
need only the design (closed-loop torque response, successive root loci,
robustness sweeps, the control chart of "what runs") can be drawn in that
time on the core the compilers leave idle, instead of after verify.

matplotlib is not thread-safe (``rc_context`` changes global settings): while
a :class:`DesignPlots` is drawing, nothing else in the process may draw. The
build asks for :meth:`DesignPlots.system_plots` and
:meth:`DesignPlots.what_runs` before it draws anything else, and the plots
are the same bytes as when drawn in line (the same functions, the same data).
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from types import SimpleNamespace

__all__ = ["DesignPlots"]


def _system_plots(drive, design) -> list[dict[str, str]]:
    from recgen.sheet.assemble import _system_plots as draw

    return draw(
        SimpleNamespace(
            drive=drive, torque=design.torque, loci=design.loci, robustness=design.robustness
        )
    )


def _what_runs(design) -> dict:
    from recgen.sheet.whatruns import whatruns_context

    return whatruns_context(design)


class DesignPlots:
    """Start drawing the design's plots now; collect them with the methods below.

    Parameters
    ----------
    drive
        The drive (its resonance sets the loci's zoom).
    design
        The vetted :class:`recgen.design.Design` (``torque``, ``loci``,
        ``robustness`` and what :func:`recgen.sheet.whatruns.whatruns_context`
        reads).
    """

    def __init__(self, drive, design) -> None:
        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="recgen-plots")
        self._system: Future = pool.submit(_system_plots, drive, design)
        self._what_runs: Future = pool.submit(_what_runs, design)
        pool.shutdown(wait=False)  # the worker ends after the two jobs

    def system_plots(self) -> list[dict[str, str]]:
        """The sheet's system plot entries (waits for them; re-raises a drawing error)."""
        return self._system.result()

    def what_runs(self) -> dict:
        """The "what runs" template context with its control chart (waits for it)."""
        return self._what_runs.result()

    def wait(self) -> None:
        """Block until nothing is drawing (before the process draws anything itself)."""
        for f in (self._system, self._what_runs):
            f.exception()
