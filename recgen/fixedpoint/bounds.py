"""Static overflow analysis: exact integer bounds per node for any input within full scale.

Every node of the fixed-point kernel is, as long as no section saturates, a
linear function of the input words and of the rounding error of each
section (``|e| <= 1/2`` LSB of that section's output). The peak of a linear
node over all inputs with ``|x| <= X`` is ``X * ||h||_1`` (h its impulse
response from that source), reached by the input ``X sign(h[n-1-m])``; the
bound of a node is therefore ``sum over sources of max|source| * ||h||_1``.
The impulse responses are computed in float64 from the stored integer
coefficients (exact in float64) until the geometric tail set by the largest
quantised pole radius is below 1e-18 of the sum; a relative margin of 1e-9
covers the float64 evaluation, and the result is rounded up to an integer.
Because every section's proved bound stays below int32 full scale, no
section saturates and the linear argument is self-consistent: that is the
proof behind ``overflow_free``. Independently of it, the coefficient rule of
:func:`~recgen.fixedpoint.formats.choose_shift` keeps the 64-bit accumulator
from wrapping even when operands are at int32 full scale.

Nodes (q31/q15): ``s{i}.acc1`` .. ``s{i}.acc5`` the accumulator after each
product term in C evaluation order (acc5 including the rounding constant),
``s{i}.y`` the section output before saturation (the states x1 x2 y1 y2 are
delayed copies of section inputs/outputs and share these bounds),
``out.prod`` the output-stage product and ``out`` the output word before
saturation (allowed to exceed full scale: the D/A's saturation, reported as
``output_saturation_possible``, not an overflow). In the cost-first plan
(:mod:`recgen.fixedpoint.costfirst`) the last section's ``y`` is such an
output node too: its gain is folded in, so it is the output word. Residue-feedback sections
add ``s{i}.fb`` (``a1 e1 + a2 e2``, bounded by the residue range: kind
"residue") and ``s{i}.acc6`` (after the feedback term); their output
rounding reaches ``y`` directly, the rounding of the feedback term (1/2
accumulator LSB) goes through ``1/A``. With the output residue: ``out.res``
(``e G``, kind "residue") and ``out.prod2`` (``y G`` plus its rounding). Float variants: ``s{i}.y``
and ``out`` in per unit against the type's largest finite value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen.core.formats import format_of
from recgen.discrete.sos import impulse_length
from recgen.fixedpoint.formats import Implementation, SectionImpl, is_folded

__all__ = ["NodeBound", "BoundsReport", "analyse_bounds"]

_MARGIN = 1e-9
_I64_MAX = 2**63 - 1
_I32_MAX = 2**31 - 1
#: One node of the analysis: its response per rounding source, its limit, its kind
#: ("acc", "section", "residue", "output") and the extra magnitude its rounding adds.
_Node = tuple[dict[str, NDArray[np.float64]], int | float, str, float]


@dataclass(frozen=True)
class NodeBound:
    """Proved peak |value| of one node, its limit and the headroom in bits."""

    name: str
    bound: int | float
    limit: int | float
    headroom_bits: float
    kind: str  # "acc", "section", "output"


@dataclass(frozen=True)
class BoundsReport:
    """All node bounds; ``overflow_free`` when no accumulator or section can overflow."""

    variant: str
    nodes: tuple[NodeBound, ...]
    overflow_free: bool
    output_saturation_possible: bool
    min_headroom_bits: float
    critical_node: str  # the node (accumulator or section) with the least headroom
    input_peak: int | float  # max |x| assumed at the internal input word
    _responses: dict[str, NDArray[np.float64]] = field(
        default_factory=dict, repr=False, compare=False
    )

    def node(self, name: str) -> NodeBound:
        """The bound of one node by name."""
        for nb in self.nodes:
            if nb.name == name:
                return nb
        raise KeyError(name)

    def headroom_bits_per_node(self) -> dict[str, float]:
        """{node: headroom bits} for the JSON report."""
        return {nb.name: nb.headroom_bits for nb in self.nodes}

    def worst_case_input(self, node: str, n: int) -> NDArray[np.int8]:
        """Signs (int8, +-1) of length n that drive ``node`` to its peak at the last sample.

        Scale them to full scale in the input word (e.g. +1 -> 2**31-1,
        -1 -> -2**31 for q31; 32767 / -32768 for q15; +-IFS for floats).
        """
        h = self._responses[node]
        hn = np.zeros(n)
        m = min(n, len(h))
        hn[:m] = h[:m]
        return np.where(hn[::-1] >= 0.0, 1, -1).astype(np.int8)

    def worst_case_words(self, node: str, n: int) -> np.ndarray:
        """:meth:`worst_case_input` already in the C input type's full-scale words."""
        s = self.worst_case_input(node, n)
        fmt = format_of(self.variant)
        if fmt.is_fixed:
            lo, hi = fmt.word_range
            return np.where(s > 0, hi, lo).astype(np.dtype(fmt.dtype))
        return (s * self.input_peak).astype(np.dtype(fmt.dtype))


def _headroom(bound: float, limit: float) -> float:
    if bound <= 0:
        return 64.0
    return math.log2(limit) - math.log2(bound)


def _shift(h: np.ndarray, k: int) -> np.ndarray:
    out = np.zeros_like(h)
    out[k:] = h[: len(h) - k]
    return out


def _length(impl: Implementation) -> int:
    radius = 0.0
    for sec in impl.sections:
        a = np.array([1.0, *sec.real_a()])
        r = np.roots(a if a[2] != 0.0 else a[:2]) if a[1] or a[2] else np.array([0.0])
        radius = max(radius, float(np.max(np.abs(r))) if r.size else 0.0)
    n = impulse_length(radius)
    return n * (len(impl.sections) + 1)  # repeated poles across sections decay slower


def _ceil_bound(x: float) -> int:
    return int(math.ceil(x * (1.0 + _MARGIN))) + 1


def analyse_bounds(impl: Implementation) -> BoundsReport:
    """Prove the peak of every node for any input within full scale (see module doc)."""
    n = _length(impl)
    fixed = impl.is_fixed
    folded = fixed and is_folded(impl)
    delta = np.zeros(n)
    delta[0] = 1.0
    x_peak: int | float = 2**31 if fixed else float(impl.input_full_scale)
    # v[u] is the current section's input response to source u
    v = {"x": delta}
    res_of: dict[int, dict[str, np.ndarray]] = {}  # residue e (acc units) per source
    nodes: dict[str, tuple[dict[str, np.ndarray], float, str, float]] = {}
    for i, sec in enumerate(impl.sections):
        v = _section_nodes(impl, i, sec, v, res_of, nodes, delta, folded)
    nodes = _output_nodes(impl, v, res_of, nodes, delta)
    result, responses = _node_bounds(impl, nodes, x_peak, folded)
    if folded:
        result = _saturating_last_section(impl, result, x_peak)
    inner = [nb for nb in result if nb.kind not in ("output", "residue")]
    crit = min(inner, key=lambda nb: nb.headroom_bits)
    out = [nb for nb in result if nb.kind == "output"][0]
    return BoundsReport(
        variant=impl.variant,
        nodes=tuple(result),
        overflow_free=all(nb.bound <= nb.limit for nb in result if nb.kind != "output"),
        output_saturation_possible=out.bound > out.limit,
        min_headroom_bits=crit.headroom_bits,
        critical_node=crit.name,
        input_peak=x_peak,
        _responses=responses,
    )


def _saturating_last_section(
    impl: Implementation, result: list[NodeBound], x_peak: int | float
) -> list[NodeBound]:
    """The folded last section's accumulators bounded term by term, not by its response.

    That section is the output and may saturate: its state words are then any int32
    (2**31), which its linear response does not bound; its input words keep their proof
    (the previous section's output, or the input). The cost-first plan's sections are
    plain (no residues), so each accumulator is the sum of its five products so far.
    """
    i = len(impl.sections) - 1
    sec = impl.sections[i]
    bounds = {nb.name: nb.bound for nb in result}
    x_in = float(x_peak) if i == 0 else float(bounds[f"s{i - 1}.y"])
    b = np.abs(np.array(sec.b, float))
    a = np.abs(np.array(sec.a, float))
    products = [b[0] * x_in, b[1] * x_in, b[2] * x_in, a[0] * 2.0**31, a[1] * 2.0**31]
    out = []
    for nb in result:
        k = nb.name.removeprefix(f"s{i}.acc")
        if k != nb.name and k.isdigit() and 1 <= int(k) <= 5:
            extra = float(2 ** (sec.q - 1)) if k == "5" else 0.0  # the rounding offset
            bound = max(nb.bound, _ceil_bound(sum(products[: int(k)]) + extra))
            nb = NodeBound(nb.name, bound, nb.limit, _headroom(bound, nb.limit), nb.kind)
        out.append(nb)
    return out


def _section_nodes(
    impl: Implementation,
    i: int,
    sec: SectionImpl,
    v: dict[str, np.ndarray],
    res_of: dict[int, dict[str, np.ndarray]],
    nodes: dict[str, _Node],
    delta: np.ndarray,
    folded: bool,
) -> dict[str, np.ndarray]:
    """Add section ``i``'s nodes; return its output response per source (the next input).

    ``v`` (the section's input responses) gains this section's rounding sources, as the
    C's rounding errors enter here; ``res_of`` gains its output residue.
    """
    n = delta.size
    fixed = impl.is_fixed
    b = np.array(sec.b, float)
    a = np.array(sec.a, float)
    scale = 1.0
    if fixed:
        scale = 2.0**sec.q
        den = np.array([1.0, a[0] / scale, a[1] / scale])
        num = b / scale
    else:
        den = np.array([1.0, a[0], a[1]])
        num = b
    v[f"e{i}"] = np.zeros(n)
    if fixed and sec.feedback:
        v[f"r{i}"] = np.zeros(n)
    carried: dict[str, NDArray[np.float64]] = {}
    p = 0  # the carried residue's fraction bits (with an input residue only)
    if fixed and sec.input_residue:
        # the previous section's residue r (acc units of 2**-p): the section runs on its
        # 63-bit value x + r / 2**p (the previous output rounding cancels), plus t, the
        # rounding of b r / 2**p (<= 1/2 in this section's acc units)
        p = impl.sections[i - 1].q
        carried = {u: res_of[i - 1].get(u, np.zeros(n)) for u in v}
        v[f"t{i}"] = np.zeros(n)
        carried[f"t{i}"] = np.zeros(n)
    vin_eff = {u: vin + carried[u] / 2.0**p if carried else vin for u, vin in v.items()}
    y = {}
    for u, vin in vin_eff.items():
        y[u] = signal.lfilter(num, den, vin)
    if carried:
        y[f"t{i}"] = signal.lfilter([1.0 / scale], den, delta)
    if fixed and sec.feedback:
        # recursion on U = y + eta (exact but for the feedback rounding r, in acc LSB);
        # the output word is y = U - eta, its rounding eta (<= 1/2) not recirculated
        y[f"r{i}"] = signal.lfilter([-1.0 / scale], den, delta)
        y[f"e{i}"] = -delta
        res_of[i] = {u: np.zeros(n) for u in y}
        res_of[i][f"e{i}"] = scale * delta  # residue e = eta 2**q (acc units)
    elif fixed:
        y[f"e{i}"] = signal.lfilter([1.0], den, delta)
    if fixed:
        _accumulator_nodes(i, sec, b, a, scale, v, y, carried, p, delta, nodes)
        # the cost-first plan's last section is the output (its gain folded in): it may
        # saturate like the D/A, which is not an overflow (docs/arithmetic.md)
        kind = "output" if folded and i == len(impl.sections) - 1 else "section"
        nodes[f"s{i}.y"] = (dict(y), _I32_MAX, kind, 0.0)
    else:
        nodes[f"s{i}.y"] = (dict(y), float(np.finfo(np.float64).max), "section", 0.0)
    return y


def _accumulator_nodes(
    i: int,
    sec: SectionImpl,
    b: np.ndarray,
    a: np.ndarray,
    scale: float,
    v: dict[str, np.ndarray],
    y: dict[str, np.ndarray],
    carried: dict[str, np.ndarray],
    p: int,
    delta: np.ndarray,
    nodes: dict[str, _Node],
) -> None:
    """Add a fixed-point section's 64-bit accumulator after each product, in the C's order
    (and its carried-residue and feedback-residue terms): each may wrap on its own."""
    n = delta.size
    acc = {u: b[0] * v[u] for u in v}
    acc[f"e{i}"] = np.zeros(n)
    terms = [
        (f"s{i}.acc1", None),
        (f"s{i}.acc2", (b[1], "x", 1)),
        (f"s{i}.acc3", (b[2], "x", 2)),
        (f"s{i}.acc4", (-a[0], "y", 1)),
        (f"s{i}.acc5", (-a[1], "y", 2)),
    ]
    for name, term in terms:
        if term is not None:
            c, which, k = term
            src = v if which == "x" else y
            acc = {u: acc[u] + c * _shift(src.get(u, np.zeros(n)), k) for u in y}
        last = name.endswith("acc5") and not sec.feedback
        extra = float(2 ** (sec.q - 1)) if last else 0.0
        nodes[name] = (dict(acc), _I64_MAX, "acc", extra)
        if carried and name.endswith("acc3"):
            # ffr = b0 r + b1 r1 + b2 r2; acc3r = acc3 + (ffr / 2**p + t)
            ffr = {
                u: b[0] * _shift(carried[u], 0)
                + b[1] * _shift(carried[u], 1)
                + b[2] * _shift(carried[u], 2)
                for u in y
            }
            nodes[f"s{i}.ffr"] = (ffr, _I64_MAX, "residue", float(2 ** (p - 1)))
            acc = {u: acc[u] + ffr[u] / 2.0**p for u in y}
            acc[f"t{i}"] = acc[f"t{i}"] + delta
            nodes[f"s{i}.acc3r"] = (dict(acc), _I64_MAX, "acc", 0.0)
    if sec.feedback:
        # fb = a1 e1 + a2 e2 with e = eta 2**q; acc6 = acc5 - (fb / 2**q + r)
        fbr = {u: np.zeros(n) for u in y}
        fbr[f"e{i}"] = scale * (a[0] * _shift(delta, 1) + a[1] * _shift(delta, 2))
        nodes[f"s{i}.fb"] = (fbr, _I64_MAX, "residue", float(2 ** (sec.q - 1)))
        acc = {u: acc[u] - fbr[u] / scale for u in y}
        acc[f"r{i}"] = acc[f"r{i}"] - delta
        nodes[f"s{i}.acc6"] = (dict(acc), _I64_MAX, "acc", float(2 ** (sec.q - 1)))


def _output_nodes(
    impl: Implementation,
    v: dict[str, np.ndarray],
    res_of: dict[int, dict[str, np.ndarray]],
    nodes: dict[str, _Node],
    delta: np.ndarray,
) -> dict[str, _Node]:
    """The nodes with the output stage's added; a float build's limits become its type's."""
    g = impl.output_gain
    if impl.is_fixed:
        qo = impl.output_q
        prod = {u: g * h for u, h in v.items()}
        if impl.output_residue:
            # out = round((y G + round(e G / 2**q)) / 2**qo): e G cancels y's rounding
            qe = impl.sections[-1].q
            res = {u: g * h for u, h in res_of[len(impl.sections) - 1].items()}
            nodes["out.prod"] = (prod, _I64_MAX, "acc", 0.0)
            nodes["out.res"] = (res, _I64_MAX, "residue", 2.0 ** (qe - 1))
            prod = {u: prod[u] + res.get(u, 0.0) / 2.0**qe for u in prod}
            prod["o"] = delta  # rounding of e G / 2**q, <= 1/2
            nodes["out.prod2"] = (prod, _I64_MAX, "acc", 2.0 ** (qo - 1))
        else:
            nodes["out.prod"] = (prod, _I64_MAX, "acc", 2.0 ** (qo - 1))
        out_limit = 2 ** (impl.fixed_word_bits - 1) - 1
        nodes["out"] = ({u: h / 2.0**qo for u, h in prod.items()}, out_limit, "output", 0.5)
    else:
        fmax = float(np.finfo(impl.number_format.dtype).max)
        nodes = {k: (r, fmax, kind, e) for k, (r, _, kind, e) in nodes.items()}
        nodes["out"] = ({u: g * h for u, h in v.items()}, fmax, "output", 0.0)
    return nodes


def _node_bounds(
    impl: Implementation, nodes: dict[str, _Node], x_peak: int | float, folded: bool
) -> tuple[list[NodeBound], dict[str, np.ndarray]]:
    """Each node's bound (the l1 norm of its response per source times the source's peak)
    and its response to the input, in node order."""
    fixed = impl.is_fixed
    g = impl.output_gain
    sources = {u for resp, *_ in nodes.values() for u in resp}
    peak = {u: (float(x_peak) if u == "x" else 0.5) for u in sources}
    result = []
    responses = {}
    for name, (resp, limit, kind, extra) in nodes.items():
        total = extra + sum(peak[u] * float(np.sum(np.abs(h))) for u, h in resp.items())
        if folded and name.startswith("out"):  # the stage takes the saturated int32 word
            top = 2.0**31 * abs(g) / (2.0**impl.output_q if name == "out" else 1.0)
            total = min(total, extra + top)
        bound: int | float = _ceil_bound(total) if fixed else total * (1.0 + _MARGIN)
        result.append(NodeBound(name, bound, limit, _headroom(bound, limit), kind))
        responses[name] = resp["x"]
    return result, responses
