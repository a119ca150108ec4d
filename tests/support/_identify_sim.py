"""PRBS identification traces from the issue-11 time simulation (``recgen.simulate``).

A drive file (the true plant) is simulated with the speed loop closed at
low rates (the REC off: an identification test runs before there is one),
a PRBS injected into the torque reference, a pulse tach, backlash on the
shaft and torque ripple; the per-plant-step traces are sampled at the 1 kHz
logging rate, and the shaft torque goes through the simulator's A/D
(:func:`recgen.simulate.loop.adc`, 12 bits over +/-2 pu) with Gaussian noise
first: with the REC off the simulator's own A/D is not sampled.
"""

from __future__ import annotations

import numpy as np

from recgen.identify.prbs import PrbsSpec, prbs_sequence

__all__ = ["LOG_RATE_HZ", "PLANT_RATE_HZ", "simulate_prbs_trace", "trace_csv"]

LOG_RATE_HZ = 1000
PLANT_RATE_HZ = 1000


def simulate_prbs_trace(
    drive,
    spec: PrbsSpec,
    *,
    preroll: int = 2,
    order: int = 1,
    backlash: float = 0.0005,
    ripple: float = 0.005,
    adc_noise: float = 0.002,
    pulses_per_rev: float = 2.0**18,
    seed: int = 7,
) -> dict[str, np.ndarray]:
    """Columns at 1 kHz (time, torque_reference, shaft_torque, motor_speed), preroll cut off.

    ``excitation_pu`` is the injected PRBS at the same samples (a drive that logs it).
    """
    from recgen.simulate import Ripple, Scenario, SimSettings
    from recgen.simulate.loop import adc, run_python
    from recgen.simulate.runner import prepare

    exc = prbs_sequence(spec)
    per = PLANT_RATE_HZ // LOG_RATE_HZ
    settings = SimSettings(
        plant_rate_hz=float(PLANT_RATE_HZ),
        speed_regulator_rate_hz=float(LOG_RATE_HZ),
        tach="pulse",
        tach_pulses_per_rev=pulses_per_rev,
        torque_limit=2.0,
        torque_regulator_order=order,
        backlash=(backlash,),
        ripple=(Ripple(6.0, ripple),),
        seed=seed,
    )
    scenario = Scenario("prbs", duration=exc.size / LOG_RATE_HZ, speed=0.5, load=0.2, ripple=True)
    # compensation "off" needs no designed filters (prepare reads them for notch/rec only)
    inputs, _ = prepare(drive, settings, scenario, "off", None, injection=np.repeat(exc, per))
    cols = run_python(inputs, None).columns
    rng = np.random.default_rng(seed)
    pick = slice(spec.period_samples * preroll * per, None, per)
    shaft = cols["shaft_torque_pu"][pick]
    shaft = np.array([adc(v, 12, 2.0) for v in shaft + rng.normal(0.0, adc_noise, shaft.size)])
    n = shaft.size
    return {
        "time": np.arange(n) / LOG_RATE_HZ,
        "torque_reference": cols["torque_reference_pu"][pick],
        "shaft_torque": shaft,
        "motor_speed": cols["measured_speed_pu"][pick],
        "excitation_pu": exc[spec.period_samples * preroll :],
    }


def trace_csv(columns: dict[str, np.ndarray], units: dict[str, str] | None = None) -> str:
    """The columns as CSV text with a ``name [unit]`` header (repr floats: exact)."""
    units = units or {}
    names = list(columns)
    header = ",".join(f"{n} [{units[n]}]" if n in units else n for n in names)
    rows = np.column_stack([columns[n] for n in names])
    body = "\n".join(",".join(repr(float(v)) for v in row) for row in rows)
    return header + "\n" + body + "\n"


#: The lab drive of the issue's external simulator, as the fit's own model (order 1).
LAB_TRUTH = dict(resonance=292.0864, antiresonance=245.0485, inertia=0.29686,
                 damping_ratio=0.015, bandwidth=200.0, delay=0.0055, speed_delay=0.0)  # fmt: skip


def periodic_trace(
    truth: dict,
    spec: PrbsSpec,
    *,
    sample_time: float = 1e-3,
    order: int = 1,
    torque_noise: float = 0.002,
    speed_noise: float = 2e-5,
    seeds: int | tuple[int, ...] = 1,
    adc_bits: int = 12,
    mechanics=None,
    output_kind: str = "speed",
    shaft_torque: bool = True,
) -> list[dict[str, np.ndarray]]:
    """Open-loop PRBS traces whose periodic steady state is exactly the fit's model.

    The PRBS is the torque reference; each output is ``G(jw_k) U_k`` per harmonic of
    the period (:func:`recgen.identify.fit.model_response`: hold, regulator, delay,
    two-inertia), then white Gaussian sensor noise, the shaft torque through a
    ``adc_bits`` A/D over +/-2 pu. One trace per seed, the noise drawn in one call.
    ``mechanics``: a :func:`chain_mechanics` response in place of the two inertias (the
    first-order regulator and delay of ``truth`` still in front of it), sampled as a log
    samples it, from the chain's own state space (:func:`_sampled_chain`).
    ``output_kind``: the motion column is the speed (``motor_speed``), its exact derivative
    (``motor_acceleration``, ``jw`` per harmonic, pu/s) or its exact integral
    (``motor_position``, ``1/jw`` per harmonic plus the mean speed's ramp, pu s), with
    white noise of ``speed_noise`` times (acceleration) or over (position) the resonance
    (the same noise as the speed's there). ``shaft_torque`` False: no torque column.
    """
    from recgen.identify.fit import model_response

    u = prbs_sequence(spec)
    per = spec.period_samples
    w = 2.0 * np.pi * np.fft.rfftfreq(per, sample_time)[1:]
    gt, gs = model_response(truth, w, sample_time, order)
    if mechanics is not None:
        gt, gs = _sampled_chain(truth, mechanics, w, sample_time)
    spectrum = np.fft.rfft(u[:per])
    shaft = np.tile(
        np.fft.irfft(np.concatenate([[0.2 * per], spectrum[1:] * gt]), per), spec.periods
    )
    s_k = 1j * w
    motion_gain = {"speed": 1.0, "acceleration": s_k, "position": 1.0 / s_k}[output_kind]
    mean = 0.5 * per if output_kind == "speed" else 0.0
    speed = np.tile(
        np.fft.irfft(np.concatenate([[mean], spectrum[1:] * gs * motion_gain]), per),
        spec.periods,
    )
    if output_kind == "position":
        speed = speed + 0.5 * np.arange(u.size) * sample_time  # the mean speed 0.5 pu
    motion_noise = speed_noise * {"speed": 1.0, "acceleration": truth["resonance"],
                                  "position": 1.0 / truth["resonance"]}[output_kind]  # fmt: skip
    motion_name = {"speed": "motor_speed", "acceleration": "motor_acceleration",
                   "position": "motor_position"}[output_kind]  # fmt: skip
    seed_list = tuple(range(seeds)) if isinstance(seeds, int) else tuple(seeds)
    out = []
    lsb = 4.0 / 2**adc_bits
    for seed in seed_list:
        rng = np.random.default_rng(seed)
        noise = rng.normal(size=(2, u.size))
        cols = {
            "time": np.arange(u.size) * sample_time,
            "torque_reference": u,
            "shaft_torque": np.round((shaft + torque_noise * noise[0]) / lsb) * lsb,
            motion_name: speed + motion_noise * noise[1],
        }
        if not shaft_torque:
            del cols["shaft_torque"]
        out.append(cols)
    return out


def chain_mechanics(inertias, stiffness, damping):
    """(shaft torque, motor speed) per unit motor torque of a chain of inertias, as a
    function of w: the first spring's torque and the first inertia's speed, from the
    chain's state space (angles, then speeds) solved at each frequency."""
    n = len(inertias)
    k_mat, c_mat = np.zeros((n, n)), np.zeros((n, n))
    for i, (k, c) in enumerate(zip(stiffness, damping, strict=True)):
        for a, b, sign in ((i, i, 1.0), (i + 1, i + 1, 1.0), (i, i + 1, -1.0), (i + 1, i, -1.0)):
            k_mat[a, b] += sign * k
            c_mat[a, b] += sign * c
    j_inv = np.diag(1.0 / np.asarray(inertias, dtype=float))
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -j_inv @ k_mat
    a[n:, n:] = -j_inv @ c_mat
    b = np.zeros(2 * n)
    b[n] = 1.0 / inertias[0]

    def response(w):
        s = 1j * np.asarray(w, dtype=float)
        rhs = np.broadcast_to(b[:, None], (s.size, 2 * n, 1))
        x = np.linalg.solve(s[:, None, None] * np.eye(2 * n) - a, rhs)[:, :, 0]
        shaft = stiffness[0] * (x[:, 0] - x[:, 1]) + damping[0] * (x[:, n] - x[:, n + 1])
        return shaft, x[:, n]

    c_shaft = np.zeros(2 * n)
    c_shaft[[0, 1, n, n + 1]] = stiffness[0], -stiffness[0], damping[0], -damping[0]
    c_speed = np.zeros(2 * n)
    c_speed[n] = 1.0
    response.state_space = (a, b, c_shaft, c_speed)
    return response


def _sampled_chain(truth: dict, mechanics, w: np.ndarray, sample_time: float):
    """(shaft torque, motor speed) of the regulator ``Tr/(s+Tr)`` and the chain from the
    held torque reference to the samples, the delay exact (design's zero-order hold)."""
    from recgen.design.sampled import zoh_delay

    am, bm, ct, cs = mechanics.state_space
    tr, n = truth["bandwidth"], am.shape[0]
    a = np.zeros((n + 1, n + 1))
    a[0, 0] = -tr
    a[1:, 0] = bm  # the regulator's output drives the chain
    a[1:, 1:] = am
    b = np.zeros(n + 1)
    b[0] = tr
    phi, g_new, g_old, k, _ = zoh_delay(a, b, sample_time, truth["delay"])
    z = np.exp(1j * w * sample_time)
    lhs = z[:, None, None] * np.eye(n + 1) - phi
    x = np.linalg.solve(lhs, (g_new + g_old / z[:, None])[..., None])[..., 0] * z[:, None] ** -k
    return x[:, 1:] @ ct, x[:, 1:] @ cs


def held_trace(
    truth: dict,
    spec: PrbsSpec,
    *,
    regulator_rate_hz: float = 180.0,
    log_rate_hz: float = 1000.0,
    oversample: int = 9,
    torque_noise: float = 0.002,
    speed_noise: float = 2e-5,
    seed: int = 0,
    regulator_output: float = 0.0,
) -> dict[str, np.ndarray]:
    """A drive whose torque reference is updated at ``regulator_rate_hz`` (the PRBS, clocked
    at the log rate, sampled by the drive's slower task), logged at ``log_rate_hz``.

    ``regulator_output`` > 0: the PRBS goes in at the log rate instead and the slow task
    adds its own output, a random value of that rms at each of its updates (a speed
    regulator at 180 Hz answering the load), held between them.

    Exact: the staircase the drive applies lives on a grid ``oversample`` times finer than
    the log (9 kHz holds both 180 Hz and 1 kHz exactly); the whole record is taken as one
    period and each output is the fine grid's hold, the regulator, the delay and the two
    inertias per harmonic; the log reads every ``oversample``-th fine sample.
    """
    fine_rate = log_rate_hz * oversample
    per_update = fine_rate / regulator_rate_hz
    u_log = prbs_sequence(spec)
    n_fine = u_log.size * oversample
    fine_t = np.arange(n_fine)
    prbs_fine = np.repeat(u_log, oversample)  # the injected PRBS as the drive sees it
    update = np.floor(fine_t / per_update) * per_update  # the last update instant
    rng = np.random.default_rng(seed)
    if regulator_output > 0.0:
        index = np.floor(fine_t / per_update).astype(int)
        steps = rng.normal(0.0, regulator_output, index[-1] + 1)
        staircase = prbs_fine + steps[index]
    else:
        staircase = prbs_fine[np.round(update).astype(int)]
    dt = 1.0 / fine_rate
    w = 2.0 * np.pi * np.fft.rfftfreq(n_fine, dt)[1:]
    from recgen.identify.fit import model_response

    gt, gs = model_response(truth, w, dt, 1)
    spectrum = np.fft.rfft(staircase)
    shaft = np.fft.irfft(np.concatenate([[0.2 * n_fine], spectrum[1:] * gt]), n_fine)
    speed = np.fft.irfft(np.concatenate([[0.5 * n_fine], spectrum[1:] * gs]), n_fine)
    pick = slice(0, None, oversample)
    noise = rng.normal(size=(2, u_log.size))
    return {
        "time": np.arange(u_log.size) / log_rate_hz,
        "torque_reference": staircase[pick],
        "shaft_torque": shaft[pick] + torque_noise * noise[0],
        "motor_speed": speed[pick] + speed_noise * noise[1],
    }
