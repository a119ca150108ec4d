/* recgen closed-loop simulation kernel: the loop of recgen/simulate/loop.py in C.
 *
 * Hand-written, C99, no dynamic memory. The generated filter of the run is
 * included through SIM_FILTER_HEADER and stepped at its sample time; every
 * operation below is the one the Python reference performs, in the same
 * order, so that the f64 run agrees with it to rounding (the contract is
 * 1e-12 pu). The Python side prepends the SIM_* configuration macros. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#if SIM_HAS_FILTER
#include SIM_FILTER_HEADER
#else
/* no compensation: a pass-through stands in for the filter (never stepped) */
typedef struct {
    double unused;
} sim_null_state_t;
static void sim_null_init_steady(sim_null_state_t *s, double x)
{
    s->unused = x;
}
static double sim_null_step(sim_null_state_t *s, double x)
{
    s->unused = x;
    return x;
}
#define SIM_FILTER_T double
#define SIM_FILTER_STATE sim_null_state_t
#define SIM_FILTER_STEP sim_null_step
#define SIM_FILTER_INIT_STEADY sim_null_init_steady
#endif

#define SIM_NCOLS 15
#define SIM_MAXN 64
#define SIM_MAXB 3
#define SIM_MAXRIP 16
/* the carried state of a run between chunks (kept in step with kernel.py): the plant
 * state, the ripple phases, then the scalars below; the integers; the filter's state */
#define SIM_DSTATE (SIM_MAXN + SIM_MAXRIP + 16)
enum {
    S_WMEAS = SIM_MAXN + SIM_MAXRIP, S_INTEG, S_FFX, S_TACH, S_TAUSR, S_FILT, S_REC, S_FF,
    S_MEAS, S_VPREV
};
enum { Q_STARTED, Q_TICK, Q_CLAMPED, Q_FIRST_TICK, Q_K0, Q_ISTATE };

/* double parameters, by index (kept in step with kernel.py) */
enum {
    P_H, P_TLIM, P_RATE, P_K1, P_K2, P_K3, P_FFG, P_FFR, P_AFF, P_PERIOD, P_PPS, P_ADCFS,
    P_DACCLAMP, P_V0, P_INTEG0, P_FF0, P_FIN0, P_TAUSR0, P_REC0, P_FILT0, P_INSCALE, P_OUTSCALE,
    P_RUNAWAY, P_GAP0
};
/* integer parameters */
enum {
    I_STEPS, I_N, I_NB, I_ITA, I_ITW, I_IW, I_ITH, I_ISE, I_ILOAD, I_NDEL, I_FRAC, I_NSPEED,
    I_NTACH, I_TACH, I_COMP, I_NFILT, I_ADCBITS, I_INLOOP, I_OUTER, I_CONV, I_NRIP, I_SHAFT0
};


static double adc(double value, int64_t bits, double fs)
{
    double lsb, top, c;
    if (bits <= 0) {
        return value;
    }
    lsb = fs / (double)((int64_t)1 << (bits - 1));
    top = (double)(((int64_t)1 << (bits - 1)) - 1);
    c = value / lsb;
    c = c < -top - 1.0 ? -top - 1.0 : (c > top ? top : c);
    return nearbyint(c) * lsb;
}

static SIM_FILTER_T to_word(double x, double scale)
{
#if SIM_FIXED
    /* saturate before the float -> int conversion, then round half to even (numpy's rint) */
    double w = x * scale;
    w = w < SIM_WORD_MIN ? SIM_WORD_MIN : (w > SIM_WORD_MAX ? SIM_WORD_MAX : w);
    w = nearbyint(w);
    return (SIM_FILTER_T)w;
#else
    (void)scale;
    return (SIM_FILTER_T)x;
#endif
}

static double from_word(SIM_FILTER_T y, double scale)
{
#if SIM_FIXED
    return (double)y / scale;
#else
    (void)scale;
    return (double)y;
#endif
}

/* the loop at rest at t = 0: the first chunk's starting state */
static void start_state(const double *dp, const int64_t *ip, const double *x0, double *vbuf,
                        double *ds, int64_t *is, unsigned char *fs)
{
    const double h = dp[P_H];
    const int64_t n = ip[I_N], iw = ip[I_IW], ith = ip[I_ITH];
    const int64_t nbuf = ip[I_NDEL] + 2;
    int64_t i;
    SIM_FILTER_STATE st;
    for (i = 0; i < n; ++i) {
        ds[i] = x0[i];
    }
    for (i = 0; i < nbuf; ++i) {
        vbuf[i] = dp[P_V0];
    }
    for (i = 0; i < ip[I_NRIP]; ++i) {
        ds[SIM_MAXN + i] = 0.0;
    }
    ds[S_WMEAS] = x0[iw];
    ds[S_INTEG] = dp[P_INTEG0];
    ds[S_FFX] = dp[P_FF0];
    ds[S_TACH] = 0.0;
    if (ip[I_TACH] == 1) {
        ds[S_TACH] = x0[ith] - x0[iw] * (double)ip[I_NTACH] * h;
    } else if (ip[I_TACH] == 2) {
        ds[S_TACH] = floor((x0[ith] - x0[iw] * (double)ip[I_NTACH] * h) * dp[P_PPS]);
    }
    ds[S_TAUSR] = dp[P_TAUSR0];
    ds[S_REC] = dp[P_REC0];
    ds[S_FILT] = dp[P_FILT0];
    ds[S_FF] = 0.0;
    ds[S_MEAS] = 0.0;
    ds[S_VPREV] = dp[P_V0];
    is[Q_TICK] = 0;
    is[Q_CLAMPED] = 0;
    SIM_FILTER_INIT_STEADY(&st, to_word(dp[P_FIN0], dp[P_INSCALE]));
    memcpy(fs, &st, sizeof st);
    is[Q_STARTED] = 1;
}

static void load_state(const double *ds, const int64_t *is, const unsigned char *fs, int64_t n,
                       int64_t nrip, double *x, double *phases, SIM_FILTER_STATE *st)
{
    int64_t i;
    (void)is;
    for (i = 0; i < n; ++i) {
        x[i] = ds[i];
    }
    for (i = 0; i < nrip; ++i) {
        phases[i] = ds[SIM_MAXN + i];
    }
    memcpy(st, fs, sizeof *st);
}

size_t recgen_sim_filter_bytes(void);

size_t recgen_sim_filter_bytes(void)
{
    return sizeof(SIM_FILTER_STATE);
}

int64_t recgen_sim_run(const double *dp, const int64_t *ip, const double *mats, const double *gaps,
                       const double *ripple, const double *x0, const double *speed_ref,
                       const double *load_in, const double *inj, const double *noise,
                       const uint8_t *drop, double *vbuf, double *out, double *fail,
                       double *ds, int64_t *is, unsigned char *fs);

int64_t recgen_sim_run(const double *dp, const int64_t *ip, const double *mats, const double *gaps,
                       const double *ripple, const double *x0, const double *speed_ref,
                       const double *load_in, const double *inj, const double *noise,
                       const uint8_t *drop, double *vbuf, double *out, double *fail,
                       double *ds, int64_t *is, unsigned char *fs)
{
    const double h = dp[P_H];
    const int64_t steps = ip[I_STEPS], n = ip[I_N], nb = ip[I_NB];
    const int64_t k0 = is[Q_K0], first_tick = is[Q_FIRST_TICK];
    const int64_t ita = ip[I_ITA], itw = ip[I_ITW], iw = ip[I_IW], ith = ip[I_ITH];
    const int64_t ise = ip[I_ISE], iload = ip[I_ILOAD], ndel = ip[I_NDEL];
    const int frac = ip[I_FRAC] != 0;
    const int64_t nbuf = ndel + 2;
    const int64_t nin = 3 + nb;
    const int64_t rsize = n * n + 2 * n + n * nin + n + 1 + nb;
    const double tlim = dp[P_TLIM];
    const double rate_lim = dp[P_RATE] * h;
    const int rate_finite = isfinite(rate_lim) != 0;
    double x[SIM_MAXN], xn[SIM_MAXN], phases[SIM_MAXRIP];
    double w_meas, integ, ff_x, tach_prev, tau_sr, filt_out, rec_out, inner_out, ff_out;
    double measured_torque = 0.0, v_prev;
    int64_t k, i, j, tick_f = 0;
    int reg_clamped = 0;
    SIM_FILTER_STATE st;
    if (n > SIM_MAXN || nb > SIM_MAXB || ip[I_NRIP] > SIM_MAXRIP) {
        return -2;
    }
    if (!is[Q_STARTED]) {
        start_state(dp, ip, x0, vbuf, ds, is, fs);
    }
    load_state(ds, is, fs, n, ip[I_NRIP], x, phases, &st);
    w_meas = ds[S_WMEAS];
    integ = ds[S_INTEG];
    ff_x = ds[S_FFX];
    tach_prev = ds[S_TACH];
    tau_sr = ds[S_TAUSR];
    filt_out = ds[S_FILT];
    rec_out = ds[S_REC];
    ff_out = ds[S_FF];
    measured_torque = ds[S_MEAS];
    v_prev = ds[S_VPREV];
    tick_f = is[Q_TICK];
    reg_clamped = (int)is[Q_CLAMPED];
    inner_out = 0.0;
    for (k = k0; k < k0 + steps; ++k) {
        int64_t key = 0, p3 = 1;
        const double *r, *phi, *g_old, *g_new, *gam, *c_tau, *offs;
        double t_off, tau_s = 0.0, sensed, w_ref, v, tl = 0.0, rc = 0.0, dac = 0.0, rip = 0.0;
        double load, u_new, u_old, gapflag = 0.0;
        for (j = 0; j < nb; ++j) {
            double d = x[itw + ip[I_SHAFT0 + j]];
            int64_t c = d > gaps[j] ? 2 : (d < -gaps[j] ? 0 : 1);
            if (c == 1) {
                gapflag = 1.0;
            }
            key += c * p3;
            p3 *= 3;
        }
        r = mats + key * rsize;
        phi = r;
        g_old = phi + n * n;
        g_new = g_old + n;
        gam = g_new + n;
        c_tau = gam + n * nin;
        t_off = c_tau[n];
        offs = c_tau + n + 1;
        for (i = 0; i < n; ++i) {
            tau_s += c_tau[i] * x[i];
        }
        tau_s += t_off;
        sensed = ise >= 0 ? x[ise] : tau_s;
        w_ref = speed_ref[k - k0];
        if (k % ip[I_NTACH] == 0) {
            if (ip[I_TACH] == 0) {
                w_meas = x[iw];
            } else if (ip[I_TACH] == 1) {
                w_meas = (x[ith] - tach_prev) / ((double)ip[I_NTACH] * h);
                tach_prev = x[ith];
            } else {
                double cnt = floor(x[ith] * dp[P_PPS]);
                w_meas = (cnt - tach_prev) / (dp[P_PPS] * (double)ip[I_NTACH] * h);
                tach_prev = cnt;
            }
        }
        if (k % ip[I_NSPEED] == 0) {
            double e = w_ref - w_meas, u_o, raw;
            int clamped;
            if (!ip[I_OUTER]) {
                u_o = w_ref;
            } else if (ip[I_CONV]) {
                u_o = dp[P_K1] * (integ + dp[P_K2] * e);
            } else {
                u_o = dp[P_K1] * integ + dp[P_K2] * w_ref;
            }
            raw = dp[P_K3] * (u_o - w_meas);
            clamped = raw > tlim || raw < -tlim;
            reg_clamped = clamped; /* held with the output until the next update */
            tau_sr = raw > tlim ? tlim : (raw < -tlim ? -tlim : raw);
            if (ip[I_OUTER] && !(clamped && ((e > 0.0) == (raw > 0.0)))) {
                integ += dp[P_PERIOD] * e;
            }
            if (dp[P_FFG] != 0.0) {
                ff_out = dp[P_FFG] * (w_ref - dp[P_FFR] * ff_x);
                ff_x = dp[P_AFF] * ff_x + (1.0 - dp[P_AFF]) / dp[P_FFR] * w_ref;
            }
        }
        if (ip[I_COMP] == 1) {
            if (k % ip[I_NFILT] == 0) {
                filt_out = from_word(SIM_FILTER_STEP(&st, to_word(tau_sr, dp[P_INSCALE])),
                                     dp[P_OUTSCALE]);
                ++tick_f;
            }
            inner_out = filt_out;
        } else {
            inner_out = tau_sr;
            if (ip[I_COMP] == 2) {
                if (k % ip[I_NFILT] == 0) {
                    double reading = drop[tick_f - first_tick] ? 0.0 : sensed + noise[tick_f - first_tick];
                    measured_torque = adc(reading, ip[I_ADCBITS], dp[P_ADCFS]);
                    rec_out = from_word(
                        SIM_FILTER_STEP(&st, to_word(measured_torque, dp[P_INSCALE])),
                        dp[P_OUTSCALE]);
                    ++tick_f;
                }
                dac = fabs(rec_out) >= dp[P_DACCLAMP] ? 1.0 : 0.0;
            }
        }
        v = inner_out + ff_out + rec_out + inj[k - k0];
        tl = reg_clamped ? 1.0 : 0.0; /* the regulator's own clamp counts too */
        if (v > tlim) {
            v = tlim;
            tl = 1.0;
        } else if (v < -tlim) {
            v = -tlim;
            tl = 1.0;
        }
        if (!ip[I_INLOOP] && rate_finite) {
            if (v - v_prev > rate_lim) {
                v = v_prev + rate_lim;
                rc = 1.0;
            } else if (v - v_prev < -rate_lim) {
                v = v_prev - rate_lim;
                rc = 1.0;
            }
        }
        v_prev = v;
        vbuf[k % nbuf] = v;
        u_new = vbuf[((k - ndel) % nbuf + nbuf) % nbuf];
        u_old = frac ? vbuf[((k - ndel - 1) % nbuf + nbuf) % nbuf] : 0.0;
        for (i = 0; i < ip[I_NRIP]; ++i) {
            rip += ripple[2 * i + 1] * sin(phases[i]);
            phases[i] += h * ripple[2 * i] * x[iw];
        }
        load = load_in[k - k0];
        out[0 * steps + (k - k0)] = (double)k * h;
        out[1 * steps + (k - k0)] = w_ref;
        out[2 * steps + (k - k0)] = x[iw];
        out[3 * steps + (k - k0)] = x[iload];
        out[4 * steps + (k - k0)] = tau_s;
        out[5 * steps + (k - k0)] = v;
        out[6 * steps + (k - k0)] = x[ita] + rip;
        out[7 * steps + (k - k0)] = load;
        out[8 * steps + (k - k0)] = w_meas;
        out[9 * steps + (k - k0)] = measured_torque;
        out[10 * steps + (k - k0)] = rec_out;
        out[12 * steps + (k - k0)] = tl;
        out[13 * steps + (k - k0)] = dac;
        out[14 * steps + (k - k0)] = gapflag;
        out[15 * steps + (k - k0)] = sensed;
        out[16 * steps + (k - k0)] = inj[k - k0];
        for (i = 0; i < n; ++i) {
            const double *row = phi + i * n;
            const double *gr = gam + i * nin;
            double acc = 0.0;
            for (j = 0; j < n; ++j) {
                acc += row[j] * x[j];
            }
            acc += g_old[i] * u_old + g_new[i] * u_new + gr[1] * load + gr[2] * rip;
            for (j = 0; j < nb; ++j) {
                acc += gr[3 + j] * offs[j];
            }
            xn[i] = acc;
        }
        if (ip[I_INLOOP] && rate_finite) {
            double delta = xn[ita] - x[ita], corr = 0.0;
            if (delta > rate_lim) {
                corr = rate_lim - delta;
            } else if (delta < -rate_lim) {
                corr = -rate_lim - delta;
            }
            if (corr != 0.0) {
                rc = 1.0;
                for (i = 0; i < n; ++i) {
                    xn[i] += gam[i * nin + 2] * corr * 0.5;
                }
                xn[ita] += corr;
            }
        }
        out[11 * steps + (k - k0)] = rc;
        for (i = 0; i < n; ++i) {
            x[i] = xn[i];
            /* the motor angle grows with the run (a speed of 1 pu for an hour is 3600 pu):
             * only a non-finite one is a runaway */
            if (!isfinite(x[i]) || (i != ith && fabs(x[i]) > dp[P_RUNAWAY])) {
                fail[0] = (double)(k + 1) * h;
                fail[1] = (double)i;
                fail[2] = x[i];
                return k;
            }
        }
    }
    ds[S_WMEAS] = w_meas;
    ds[S_INTEG] = integ;
    ds[S_FFX] = ff_x;
    ds[S_TACH] = tach_prev;
    ds[S_TAUSR] = tau_sr;
    ds[S_FILT] = filt_out;
    ds[S_REC] = rec_out;
    ds[S_FF] = ff_out;
    ds[S_MEAS] = measured_torque;
    ds[S_VPREV] = v_prev;
    is[Q_TICK] = tick_f;
    is[Q_CLAMPED] = reg_clamped;
    for (i = 0; i < n; ++i) {
        ds[i] = x[i];
    }
    for (i = 0; i < ip[I_NRIP]; ++i) {
        ds[SIM_MAXN + i] = phases[i];
    }
    memcpy(fs, &st, sizeof st);
    return -1;
}
