"""A sweep's results: the per-draw table (CSV, Parquet), its summary and its plots.

Per compensation the summary gives the number of draws, how many diverged
and how many settled, the 5/50/95 % quantiles and the worst value of each
metric over the draws that have it (a diverged run has none; a run that
never settles has no settle time), and, with ``[sweep] torque_rating``, the
probability that the peak shaft torque exceeds the rating: ``k / n`` with a
diverged run counted as exceeding (its torque ran away), and the exact
(Clopper-Pearson) 95 % interval of :func:`scipy.stats.binomtest`, which
stays honest for few draws and for k = 0.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, TypedDict

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.stats import binomtest

from recgen.sheet.plots import COLOURS, fit_margins, styled_pyplot, svg_from_figure
from recgen.sweep.engine import METRICS, Row

if TYPE_CHECKING:
    from recgen.core.scenarios import SweepQuantity

__all__ = [
    "QUANTILES",
    "MetricStats",
    "Exceedance",
    "CompensationSummary",
    "table_rows",
    "columns_of",
    "table_csv",
    "table_parquet",
    "summarise",
    "plots",
]

QUANTILES = (0.05, 0.5, 0.95)
_FLAGS = ("diverged", "settled", "stable")


class MetricStats(TypedDict):
    """One metric over the draws that have it (None throughout when none has)."""

    count: int
    quantiles: dict[str, float] | None  # "p05", "p50", "p95"
    max: float | None
    mean: float | None


class Exceedance(TypedDict):
    """P(peak shaft torque > rating) with its exact 95 % interval."""

    exceeding: int
    draws: int
    probability: float
    ci95: list[float]
    method: str


class CompensationSummary(TypedDict):
    """One compensation's entry of the summary (summary.json, sweep.json)."""

    draws: int
    diverged: int
    settled: int
    stable: int
    metrics: dict[str, MetricStats]
    torque_rating_pu: float | None
    exceedance: Exceedance | None


def columns_of(quantities: Iterable[SweepQuantity]) -> list[str]:
    """The table's columns: draw, compensation, each factor, the metrics and verdicts."""
    return [
        "draw",
        "compensation",
        *(f"{q.name}_factor" for q in quantities),
        *METRICS,
        *_FLAGS,
        "exceeds_rating",
    ]


def table_rows(
    done: Mapping[int, list[Row]], compensations: Sequence[str], rating: float | None
) -> list[Row]:
    """The rows in draw order, compensations in the order given, with ``exceeds_rating``."""
    order = {c: k for k, c in enumerate(compensations)}
    rows: list[Row] = []
    for i in sorted(done):
        for r in sorted(done[i], key=lambda r: order[r["compensation"]]):
            peak = r["peak_shaft_torque_pu"]
            exceeds = None if rating is None else bool(r["diverged"] or peak > rating)
            rows.append({**r, "exceeds_rating": exceeds})
    return rows


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def table_csv(rows: Sequence[Row], columns: Sequence[str]) -> str:
    """draws.csv: one line per draw and compensation; an empty cell is "no value"."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def table_parquet(rows: Sequence[Row], columns: Sequence[str]) -> bytes:
    """draws.parquet: the same table with typed columns (nulls where the CSV is empty)."""
    types = {"draw": pa.int64(), "compensation": pa.string()}
    types.update({c: pa.bool_() for c in (*_FLAGS, "exceeds_rating")})
    arrays = [pa.array([r.get(c) for r in rows], type=types.get(c, pa.float64())) for c in columns]
    buf = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_arrays(arrays, names=columns), buf, compression="zstd")
    data: bytes = buf.getvalue().to_pybytes()  # pyarrow ships no types
    return data


def _stats(values: Iterable[float | None]) -> MetricStats:
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not x.size:
        return {"count": 0, "quantiles": None, "max": None, "mean": None}
    q = np.quantile(x, QUANTILES)
    return {
        "count": int(x.size),
        "quantiles": {
            f"p{round(p * 100):02d}": float(v) for p, v in zip(QUANTILES, q, strict=True)
        },
        "max": float(np.max(x)),
        "mean": float(np.mean(x)),
    }


def exceedance(k: int, n: int) -> Exceedance:
    """P(peak shaft torque > rating): k of n, with the exact 95 % interval."""
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    return {
        "exceeding": k,
        "draws": n,
        "probability": k / n,
        "ci95": [float(ci.low), float(ci.high)],
        "method": "Clopper-Pearson (scipy.stats.binomtest, exact)",
    }


def summarise(
    rows: Sequence[Row], compensations: Sequence[str], torque_rating: float | None
) -> dict[str, CompensationSummary]:
    """Per compensation: counts, quantiles of every metric, and the exceedance probability."""
    out: dict[str, CompensationSummary] = {}
    for comp in compensations:
        mine = [r for r in rows if r["compensation"] == comp]
        n = len(mine)
        rated = torque_rating is not None and n > 0
        k = sum(bool(r["exceeds_rating"]) for r in mine) if rated else 0
        out[comp] = {
            "draws": n,
            "diverged": sum(r["diverged"] for r in mine),
            "settled": sum(r["settled"] for r in mine),
            "stable": sum(r["stable"] for r in mine),
            "metrics": {m: _stats([r[m] for r in mine]) for m in METRICS},
            "torque_rating_pu": torque_rating if rated else None,
            "exceedance": exceedance(k, n) if rated else None,
        }
    return out


def plots(
    rows: Sequence[Row],
    quantities: Sequence[SweepQuantity],
    compensations: Sequence[str],
    torque_rating: float | None,
) -> dict[str, str]:
    """SVGs: the peak-torque and settle-cycle histograms, and peak torque against each factor."""
    plt, style = styled_pyplot()
    out: dict[str, str] = {}
    for metric, label in (
        ("peak_shaft_torque_pu", "peak shaft torque (pu)"),
        ("settle_cycles", "settle cycles"),
    ):
        with plt.rc_context(style):
            fig, ax = plt.subplots(figsize=(7.0, 3.2))
            for k, comp in enumerate(compensations):
                x = [r[metric] for r in rows if r["compensation"] == comp and r[metric] is not None]
                if x:
                    ax.hist(x, bins=30, histtype="step", color=COLOURS[k], label=comp)
            if metric == "peak_shaft_torque_pu" and torque_rating is not None:
                ax.axvline(torque_rating, color="0.2", linestyle="--", label="rating")
            ax.set_xlabel(label)
            ax.set_ylabel("draws")
            ax.legend(loc="best")
            fit_margins(fig)
            out[f"hist_{metric}.svg"] = svg_from_figure(fig, f"sweep-hist-{metric}")
    if quantities:
        with plt.rc_context(style):
            n = len(quantities)
            cols = min(n, 2)
            nrows = (n + cols - 1) // cols
            fig, axes = plt.subplots(nrows, cols, figsize=(7.0, 2.3 * nrows), squeeze=False)
            for i, ax in enumerate(axes.flat):
                if i >= n:
                    ax.set_visible(False)
                    continue
                q = quantities[i]
                for k, comp in enumerate(compensations):
                    pts = [
                        (r[f"{q.name}_factor"], r["peak_shaft_torque_pu"])
                        for r in rows
                        if r["compensation"] == comp and r["peak_shaft_torque_pu"] is not None
                    ]
                    if pts:
                        xs, ys = zip(*pts, strict=True)
                        ax.plot(xs, ys, ".", color=COLOURS[k], markersize=2.5, label=comp)
                if torque_rating is not None:
                    ax.axhline(torque_rating, color="0.2", linestyle="--", linewidth=0.8)
                ax.set_xlabel(f"{q.name} / nominal")
                ax.set_ylabel("peak torque (pu)")
                ax.legend(loc="best", fontsize=6)
            fit_margins(fig)
            out["peak_torque_vs_parameters.svg"] = svg_from_figure(fig, "sweep-scatter")
    return out
