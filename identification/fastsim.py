"""The identification model compiled: `model.simulate` for B parameter sets x L logs.

The same RK4 as `model.simulate_reference` (the numpy version, kept for the tests), in
the same order of floating-point operations, with the same clamps (pitch short of gimbal
lock, rates finite and bounded), the same first-order motor lag (switched on for the whole
batch when any parameter set has tau_motor > 0, as there) and the same output conversion
to Euler rates for logs that hold Euler rates.  Each (parameter set, log) trajectory is an
independent scalar loop, so the result does not depend on the number of threads.

The numpy version steps all logs together over the longest window; here each trajectory
can stop at its own window (`rows`), which the fit uses: rows past a log's window are
padding that no residual reads.
"""

from __future__ import annotations

import math

import numba

#: parameter columns of the packed (B, NPARAM) array
PARAM_NAMES = tuple(f"G{i}" for i in range(1, 12)) + (
    "k_roll", "k_pitch", "c_roll", "c_pitch", "c_yaw", "f_roll", "f_pitch", "f_yaw", "tau_motor", "o_roll", "o_pitch")
TAU = PARAM_NAMES.index("tau_motor")


@numba.njit(cache=True, inline="always")
def _coulomb(f, rate, smooth):
    """f tanh(rate / smooth), skipped where it is 0 anyway: friction off, or a locked axis
    (its rate stays exactly 0)."""
    return f * math.tanh(rate / smooth) if f != 0.0 and rate != 0.0 else 0.0


@numba.njit(cache=True, inline="always")
def _deriv(g, p, q, r, sp, cp, st, ct, tt, tl, tm, tn, o_r, f0, f1, f2, smooth):
    """Derivative of (phi, theta, psi, p, q, r): `model._rhs` for one trajectory, term by term,
    given sin and cos of phi, sin, cos and tan of theta."""
    pd = g[0] * p * q - g[1] * q * r + g[2] * tl + g[3] * tn + g[4] * q * o_r
    qd = g[5] * p * r - g[6] * (p * p - r * r) + g[7] * tm - g[8] * p * o_r
    rd = g[9] * p * q - g[0] * q * r + g[3] * tl + g[10] * tn
    pd = pd + g[11] * sp * ct + g[20] * cp * ct - g[13] * p - _coulomb(g[16], p, smooth)
    qd = qd + g[12] * st + g[21] * cp * ct - g[14] * q - _coulomb(g[17], q, smooth)
    rd = rd - g[15] * r - _coulomb(g[18], r, smooth)
    pd = pd * f0
    qd = qd * f1
    rd = rd * f2
    s = q * sp + r * cp
    return p + s * tt, q * cp - r * sp, s / ct, pd, qd, rd


@numba.njit(cache=True, inline="always")
def _stage(g, phi, th, p, q, r, tl, tm, tn, o_r, f0, f1, f2, smooth):
    return _deriv(g, p, q, r, math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.tan(th), tl, tm, tn,
                  o_r, f0, f1, f2, smooth)


@numba.njit(cache=True, inline="always")
def _rates_clamped(v, lim):
    """np.clip(np.nan_to_num(v, nan=0.0), -lim, lim)."""
    if v != v:
        return 0.0
    if v > lim:
        return lim
    if v < -lim:
        return -lim
    return v


@numba.njit(cache=True, inline="always")
def _trajectory(g, x0, om, f0, f1, f2, dt, euler, rows, lag, bdcg, dd, substeps, smooth, pitch_clamp,
                rate_clamp, out):
    """One (parameter set, log) trajectory into out (N, 6), its first `rows` rows."""
    h = dt / substeps
    tau = g[TAU]
    alpha = 1.0
    if lag and tau > 0:
        alpha = 1.0 - math.exp(-(dt / substeps) / max(tau, 1e-9))
    phi, th, psi, p, q, r = x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]
    w0, w1, w2, w3 = om[0, 0], om[0, 1], om[0, 2], om[0, 3]
    hh = 0.5 * h
    h6 = h / 6.0
    for k in range(rows):
        # the state's trig, for the output and the first RK4 stage
        sp, cp, st, ct, tt = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.tan(th)
        out[k, 0] = phi
        out[k, 1] = th
        out[k, 2] = psi
        if euler:
            s = q * sp + r * cp
            out[k, 3] = p + s * tt
            out[k, 4] = q * cp - r * sp
            out[k, 5] = s / ct
        else:
            out[k, 3] = p
            out[k, 4] = q
            out[k, 5] = r
        c0, c1, c2, c3 = om[k, 0], om[k, 1], om[k, 2], om[k, 3]
        for sub in range(substeps):
            if lag:
                w0 = w0 + alpha * (c0 - w0)
                w1 = w1 + alpha * (c1 - w1)
                w2 = w2 + alpha * (c2 - w2)
                w3 = w3 + alpha * (c3 - w3)
            else:
                w0, w1, w2, w3 = c0, c1, c2, c3
            s0, s1, s2, s3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
            tl = bdcg * (s1 - s3)
            tm = bdcg * (s0 - s2)
            tn = dd * (s0 - s1 + s2 - s3)
            o_r = w0 - w1 + w2 - w3
            if sub > 0:
                sp, cp, st, ct, tt = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.tan(th)
            a0, a1, a2, a3, a4, a5 = _deriv(g, p, q, r, sp, cp, st, ct, tt, tl, tm, tn, o_r, f0, f1, f2, smooth)
            b0, b1, b2, b3, b4, b5 = _stage(g, phi + hh * a0, th + hh * a1, p + hh * a3, q + hh * a4,
                                            r + hh * a5, tl, tm, tn, o_r, f0, f1, f2, smooth)
            c0_, c1_, c2_, c3_, c4_, c5_ = _stage(g, phi + hh * b0, th + hh * b1, p + hh * b3, q + hh * b4,
                                                  r + hh * b5, tl, tm, tn, o_r, f0, f1, f2, smooth)
            d0, d1, d2, d3, d4, d5 = _stage(g, phi + h * c0_, th + h * c1_, p + h * c3_, q + h * c4_,
                                            r + h * c5_, tl, tm, tn, o_r, f0, f1, f2, smooth)
            phi = phi + h6 * (a0 + 2 * b0 + 2 * c0_ + d0)
            th = th + h6 * (a1 + 2 * b1 + 2 * c1_ + d1)
            psi = psi + h6 * (a2 + 2 * b2 + 2 * c2_ + d2)
            p = p + h6 * (a3 + 2 * b3 + 2 * c3_ + d3)
            q = q + h6 * (a4 + 2 * b4 + 2 * c4_ + d4)
            r = r + h6 * (a5 + 2 * b5 + 2 * c5_ + d5)
            th = pitch_clamp if th > pitch_clamp else -pitch_clamp if th < -pitch_clamp else th
            p = _rates_clamped(p, rate_clamp)
            q = _rates_clamped(q, rate_clamp)
            r = _rates_clamped(r, rate_clamp)


@numba.njit(cache=True)
def _run_serial(P, x0, omega, free, dt, euler, rows, active, lag, bdcg, dd, substeps, smooth, pitch_clamp, rate_clamp,
                out):
    """The active (parameter set, log) trajectories: P (B, NPARAM), per log x0 (L, 6),
    omega (L, N, 4), free (L, 3), dt, euler, rows (L,); active (B, L); out (B, L, N, 6)."""
    nl = x0.shape[0]
    for job in range(P.shape[0] * nl):
        ib = job // nl
        il = job - ib * nl
        if active[ib, il]:
            _trajectory(P[ib], x0[il], omega[il], free[il, 0], free[il, 1], free[il, 2], dt[il], euler[il],
                        rows[il], lag, bdcg, dd, substeps, smooth, pitch_clamp, rate_clamp, out[ib, il])


@numba.njit(cache=True, parallel=True)
def _run_parallel(P, x0, omega, free, dt, euler, rows, active, lag, bdcg, dd, substeps, smooth, pitch_clamp,
                  rate_clamp, out):
    """`_run_serial` with the trajectories spread over threads (each one written by one thread)."""
    nl = x0.shape[0]
    for job in numba.prange(P.shape[0] * nl):
        ib = job // nl
        il = job - ib * nl
        if active[ib, il]:
            _trajectory(P[ib], x0[il], omega[il], free[il, 0], free[il, 1], free[il, 2], dt[il], euler[il],
                        rows[il], lag, bdcg, dd, substeps, smooth, pitch_clamp, rate_clamp, out[ib, il])
