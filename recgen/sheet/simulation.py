"""Context of the sheet's "Time simulation" section (``recgen build``'s default scenarios)."""

from __future__ import annotations

from recgen.sheet.render import fmt

__all__ = ["simulation_context"]


def _cycles(x: float | None) -> str:
    return "never" if x is None else fmt(x, 3)


def _mode(zeta: float | None, wn: float | None) -> str:
    """The least damped mode's damping ('-' when the response is not free)."""
    if zeta is None or wn is None:
        return "-"
    return fmt(zeta, 3)


def simulation_context(sim) -> dict:
    """Rows per run, the rule and the verdict; ``available`` False without a simulation."""
    if sim is None:
        return {"available": False}
    rows = [
        {
            "scenario": r["scenario"],
            "compensation": r["compensation"],
            "peak": fmt(r["peak_shaft_torque_pu"], 3),
            "taf": fmt(r["taf"], 3),
            "settle_cycles": _cycles(r["settle_cycles"]),
            "settle_s": fmt(r["settle_s"], 3),
            "damping": fmt(r["effective_damping"], 3),
            "mode": _mode(r.get("resonant_damping"), r.get("resonant_frequency_rad_s")),
            "droop": fmt(r["speed_droop_pu"], 3),
            "recovery": fmt(r["recovery_s"], 3),
            "clamps": ", ".join(
                f"{label} {fmt(r[key], 3)} s"
                for key, label in (
                    ("rate_clamp_s", "rate"),
                    ("torque_limit_s", "limit"),
                    ("dac_clamp_s", "D/A"),
                    ("backlash_s", "gap"),
                )
                if r[key]
            )
            or "-",
        }
        for r in sim.runs
    ]
    return {
        "available": True,
        "rows": rows,
        "rule": sim.rule,
        "passed": sim.passed,
        "variant": sim.variant,
        "failures": list(sim.failures),
        "findings": list(sim.findings),
        "speed_period": (
            ""
            if sim.speed_period_s is None
            else f"{fmt(sim.speed_period_s * 1e3, 6)} ms ({fmt(1.0 / sim.speed_period_s, 6)} Hz, "
            f"{sim.speed_period_source})"
        ),
    }
