"""The ``rec.*`` keys the issue asks design.json for (shared by the REC and CLI tests)."""

__all__ = ["REC_KEYS"]

REC_KEYS = (
    "order",
    "poles",
    "zeros",
    "gain",
    "output_gain",
    "dc_gain",
    "state_feedback_poles",
    "estimator_poles",
    "compensator_poles",
    "lqr_weight",
    "ltr_q",
    "derating_db",
)
