"""The accuracy/cost dial: a filter's precision plan chosen against a budget.

``[precision]`` in the drive file (:mod:`recgen.config.precision`) gives per
filter an error budget (``<role>_error_lsb``: the cheapest plan whose
predicted RMS rounding error, :func:`~recgen.fixedpoint.plans.predicted_rms_lsb`,
stays within it) or a cost budget (``<role>_cost``: the most accurate plan
that needs at most that many Cortex-M4F instructions per sample). Without a
budget the default plan stands. Every plan has the same coefficient words and
passes the same overflow proof, so the choice changes only which runtime
helpers the C calls, and verify checks the chosen plan bit for bit.

The cost of a plan must be known while building, where no cross compiler or
emulator need be installed, so it comes from :func:`estimated_m4f_instructions`:
the operations the generated C executes per sample (32x32->64 multiplies,
roundings, the residue bookkeeping, the output clamp), weighted by
per-operation costs fitted by least squares to the emulated Cortex-M4F counts
of every plan of the lab filters (``benchmarks/bench_plans.py``, strict
``-O2``). The test suite checks the estimate against the emulator; the sheet
shows both.

What the model does not see: whether a section keeps its saturation test.
Every lab plan it is fitted on steps all sections without it (the overflow
proof holds there, :mod:`recgen.fixedpoint.inrange`), and the output stage,
which always saturates, is in every plan and so in the weights. A section
that keeps the test (``a1 + a2 > 0``, a notch above a third of Nyquist)
costs about five instructions more per sample than estimated
(docs/cortexm.md); a ``sat`` count would need measured plans with such
sections to fit its weight, which the benchmark does not have.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources

import numpy as np

from recgen.core.drive import Budget
from recgen.fixedpoint.formats import Implementation, is_folded
from recgen.fixedpoint.plans import dial_plans, plan_of, predicted_rms_lsb
from recgen.fixedpoint.stageloop import loop_instructions

__all__ = [
    "M4F_WEIGHTS",
    "WEIGHTS_FILE",
    "Choice",
    "apply_budget",
    "choose_plan",
    "estimated_m4f_instructions",
    "fit_weights",
    "operation_counts",
]

#: Where :data:`M4F_WEIGHTS` comes from: written by ``benchmarks/bench_plans.py`` (the
#: least-squares fit to the emulated plans of results_plans.md; a test refits it).
WEIGHTS_FILE = "m4f_weights.json"


def _load_weights() -> dict[str, float]:
    """The committed per-operation weights (see :data:`WEIGHTS_FILE`)."""
    data = json.loads((resources.files("recgen.fixedpoint") / WEIGHTS_FILE).read_text())
    return {k: float(v) for k, v in data["weights"].items()}


#: Cortex-M4F instructions per operation, fitted by least squares to every emulated lab
#: plan (q31 and q15, strict -O2): the per-sample constant (negative when the loop's load,
#: store and branch fold into the other weights, less what the two-sample loop saves), one
#: 32x32->64 multiply-accumulate with a nonzero coefficient (with its state move and
#: literal load), one rounding (section, residue term or output stage), the residue
#: bookkeeping of a residue-feedback section, the output clamp, the q15 input and output
#: words. Kept in :data:`WEIGHTS_FILE`.
M4F_WEIGHTS = _load_weights()


def operation_counts(impl: Implementation) -> dict[str, int]:
    """What the generated C executes per sample of fixed-point ``impl``, by kind.

    Not counted: the saturation test a section keeps without the overflow proof
    (see the module docstring); every rounding counts alike.
    """
    macs = rounds = wide = 0
    for sec in impl.sections:
        b_nz = sum(int(v) != 0 for v in sec.b)
        a_nz = sum(int(v) != 0 for v in sec.a)
        macs += b_nz + a_nz
        rounds += 1
        if sec.feedback:
            macs += a_nz  # a1 e1 + a2 e2
            rounds += 1
            wide += 1
        if sec.input_residue:
            macs += b_nz  # b0 r + b1 r1 + b2 r2
            rounds += 1
    macs += 1  # output gain
    rounds += 1
    if impl.output_residue:
        macs += 1
        rounds += 1
    return {
        "sample": 1,
        "mac": macs,
        "round": rounds,
        "feedback": wide,
        "clamp": int(impl.clamp_word is not None),
        "q15": int(impl.word_bits == 16),
    }


def estimated_m4f_instructions(impl: Implementation) -> float:
    """Estimated Cortex-M4F instructions per sample of ``impl``'s ``_process`` (see module).

    The cost-first plan runs hand-written stage loops, not the compiled helpers the
    weights are fitted to: its figure is counted from the loops themselves
    (:func:`recgen.fixedpoint.stageloop.loop_instructions`).
    """
    if is_folded(impl):
        return loop_instructions(impl)
    return sum(M4F_WEIGHTS[k] * n for k, n in operation_counts(impl).items())


@dataclass(frozen=True)
class Choice:
    """The plan chosen for a budget, with what decided it."""

    plan: tuple[str, ...]
    implementation: Implementation
    predicted_rms_lsb: float
    estimated_instructions: float
    budget: Budget
    met: bool  # False: no plan meets the budget; the nearest one is taken


#: (plan, implementation, predicted RMS error in LSB, estimated instructions) of one candidate.
_Row = tuple[tuple[str, ...], Implementation, float, float]


def choose_plan(impl: Implementation, budget: Budget) -> Choice:
    """The plan of fixed-point ``impl`` for ``budget`` (see module); ties go to the default.

    When no plan meets the budget, the nearest is taken (the most accurate
    for an error budget, the cheapest for a cost budget) and ``met`` is False.
    """
    default = plan_of(impl)
    rows: list[_Row] = []
    for plan, im in dial_plans(impl):
        rows.append((plan, im, predicted_rms_lsb(im), estimated_m4f_instructions(im)))

    def pick(candidates: list[_Row], key: Callable[[_Row], tuple[float, float]]) -> _Row:
        return min(candidates, key=lambda r: (key(r), r[0] != default))

    if budget.error_lsb is not None:
        ok = [r for r in rows if r[2] <= budget.error_lsb]
        best = pick(ok, lambda r: (r[3], r[2])) if ok else pick(rows, lambda r: (r[2], r[3]))
    elif budget.cost is not None:
        # errors equal to a thousandth of an LSB are a tie (q15: every plan is at the
        # output rounding's floor), which the cheaper plan wins
        ok = [r for r in rows if r[3] <= budget.cost]
        best = (
            pick(ok, lambda r: (round(r[2], 3), r[3])) if ok else pick(rows, lambda r: (r[3], r[2]))
        )
    else:
        ok = rows
        best = next(r for r in rows if r[0] == default)
    plan, im, err, cost = best
    return Choice(plan, im, err, cost, budget, met=bool(ok))


def apply_budget(
    impl: Implementation, budget: Budget | None
) -> tuple[Implementation, Choice | None]:
    """``impl`` with the plan ``budget`` picks (:meth:`recgen.core.drive.Drive.precision_budget`).

    Float variants and filters without a budget (None) keep their default plan (choice None).
    """
    if budget is None or not impl.is_fixed:
        return impl, None
    choice = choose_plan(impl, budget)
    return choice.implementation, choice


def fit_weights(points: Sequence[tuple[Implementation, float]]) -> dict[str, float]:
    """Least-squares weights (0.1 instruction steps) from ``[(Implementation, instructions), ...]``.

    ``benchmarks/bench_plans.py`` fits them to its emulated counts and writes
    :data:`WEIGHTS_FILE`; a test refits the committed table.
    """
    keys = list(operation_counts(points[0][0]))  # every kind counted, not only the fitted ones
    a = np.array([[operation_counts(im)[k] for k in keys] for im, _ in points], dtype=float)
    b = np.array([c for _, c in points], dtype=float)
    w, *_ = np.linalg.lstsq(a, b, rcond=None)
    return {k: round(float(v), 1) + 0.0 for k, v in zip(keys, w, strict=True)}
