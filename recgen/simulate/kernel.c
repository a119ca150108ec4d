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

int64_t recgen_sim_run(const double *dp, const int64_t *ip, const double *mats, const double *gaps,
                       const double *ripple, const double *x0, const double *speed_ref,
                       const double *load_in, const double *inj, const double *noise,
                       const uint8_t *drop, double *vbuf, double *out, double *fail);

int64_t recgen_sim_run(const double *dp, const int64_t *ip, const double *mats, const double *gaps,
                       const double *ripple, const double *x0, const double *speed_ref,
                       const double *load_in, const double *inj, const double *noise,
                       const uint8_t *drop, double *vbuf, double *out, double *fail)
{
    const double h = dp[P_H];
    const int64_t steps = ip[I_STEPS], n = ip[I_N], nb = ip[I_NB];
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
    for (i = 0; i < n; ++i) {
        x[i] = x0[i];
    }
    for (i = 0; i < nbuf; ++i) {
        vbuf[i] = dp[P_V0];
    }
    for (i = 0; i < ip[I_NRIP]; ++i) {
        phases[i] = 0.0;
    }
    w_meas = x[iw];
    integ = dp[P_INTEG0];
    ff_x = dp[P_FF0];
    tach_prev = 0.0;
    if (ip[I_TACH] == 1) {
        tach_prev = x[ith] - x[iw] * (double)ip[I_NTACH] * h;
    } else if (ip[I_TACH] == 2) {
        tach_prev = floor((x[ith] - x[iw] * (double)ip[I_NTACH] * h) * dp[P_PPS]);
    }
    tau_sr = dp[P_TAUSR0];
    rec_out = dp[P_REC0];
    filt_out = dp[P_FILT0];
    inner_out = 0.0;
    ff_out = 0.0;
    v_prev = dp[P_V0];
    SIM_FILTER_INIT_STEADY(&st, to_word(dp[P_FIN0], dp[P_INSCALE]));
    for (k = 0; k < steps; ++k) {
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
        w_ref = speed_ref[k];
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
                    double reading = drop[tick_f] ? 0.0 : sensed + noise[tick_f];
                    measured_torque = adc(reading, ip[I_ADCBITS], dp[P_ADCFS]);
                    rec_out = from_word(
                        SIM_FILTER_STEP(&st, to_word(measured_torque, dp[P_INSCALE])),
                        dp[P_OUTSCALE]);
                    ++tick_f;
                }
                dac = fabs(rec_out) >= dp[P_DACCLAMP] ? 1.0 : 0.0;
            }
        }
        v = inner_out + ff_out + rec_out + inj[k];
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
        load = load_in[k];
        out[0 * steps + k] = (double)k * h;
        out[1 * steps + k] = w_ref;
        out[2 * steps + k] = x[iw];
        out[3 * steps + k] = x[iload];
        out[4 * steps + k] = tau_s;
        out[5 * steps + k] = v;
        out[6 * steps + k] = x[ita] + rip;
        out[7 * steps + k] = load;
        out[8 * steps + k] = w_meas;
        out[9 * steps + k] = measured_torque;
        out[10 * steps + k] = rec_out;
        out[12 * steps + k] = tl;
        out[13 * steps + k] = dac;
        out[14 * steps + k] = gapflag;
        out[15 * steps + k] = sensed;
        out[16 * steps + k] = inj[k];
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
        out[11 * steps + k] = rc;
        for (i = 0; i < n; ++i) {
            x[i] = xn[i];
            if (!isfinite(x[i]) || fabs(x[i]) > dp[P_RUNAWAY]) {
                fail[0] = (double)(k + 1) * h;
                fail[1] = (double)i;
                fail[2] = x[i];
                return k;
            }
        }
    }
    return -1;
}
