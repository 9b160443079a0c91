"""Compiled (numba) twin of `model.control`: `agent_control` at a sixth of the cost.

`control.agent_control_reference` (with `avoidance.pair_avoidance`, `avoidance_linear`,
`avoidance_angular` and `switching_mode`) is the reference: for the one to three neighbours an
agent perceives it spends some hundred NumPy calls on arrays of that size, about 0.27 ms a
call in a run of case (b) (100 agents, about one call a step, a tenth of the step), where this
path takes about 0.04 ms (0.17 and 0.02 ms on the same calls replayed in a loop:
benchmarks/agent_control_speed.py). `agent_control_fast` forms only what the switching law
needs, (u_i, omega_i, mode), in two compiled passes (`_prepare`, `_gradients`) with the same
floating-point operations in the same order. What numba would round differently stays
with NumPy, called on the arrays between the passes exactly as the reference calls it:
np.arctan2 (the bearing), np.exp (e^-v, e^-w and e^(v_min - v)), the cubes `x ** 3` (np.power)
and the products `@` (BLAS, with fused multiply-adds, whose rows round according to how many
there are), each on an array of the shape the reference gives it. The sums are NumPy's: for
a 1-D array, 0.0 + its pairwise sum (`_np_sum`, the same additions in the same order); the
product of the sigma_ij is a plain loop from the left, as np.prod's. np.cos, np.sin, np.hypot
and np.mod round as the C library's that numba calls. tests/test_avoidance_fast.py checks all
of it against the reference, bit for bit, and these claims on a million values each.

`agent_control_fast` takes plain numbers and arrays (`control.agent_control_compiled` unpacks
the neighbours, the avoidance parameters and the gains) and returns None for what it does not
cover (then the caller takes the reference): inputs that are not plain float64 arrays of the
documented shapes (omni: bool), and non-finite inputs. Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import fastmath  # noqa: F401  (its import runs skip_blas_probe: numba without scipy.linalg)

_F8 = np.dtype(np.float64)
_B1 = np.dtype(np.bool_)
_NO_ARRAY = np.zeros(0)
_NO_FLAGS = np.zeros(0, dtype=np.bool_)
COVERAGE, AVOID_FULL, AVOID_LINEAR = 0, 1, 2  # as in `model.control` (a kernel imports no model)

# rows of `_prepare`'s (_ROWS, K) work array
_DEN_V, _DEN_W, _NEG_V, _NEG_W = 0, 1, 2, 3  # bases of the cubes, arguments of the exps
_PX, _PY, _DIST, _D, _V, _NUM_V, _NUM_W, _SIG, _SIGP = 4, 5, 6, 7, 8, 9, 10, 11, 12
_BAND, _BAND_W, _INSIDE = 13, 14, 15  # 1.0 / 0.0 flags
_ROWS = 16


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _pairwise_block(a: np.ndarray, lo: int, n: int) -> float:
    """NumPy's pairwise sum (`DOUBLE_pairwise_sum`) of a[lo:lo + n], n <= 128: a plain loop
    below 8 terms, else eight accumulators, combined in pairs, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _pairwise(a: np.ndarray, lo: int, n: int) -> float:
    """NumPy's pairwise sum of a[lo:lo + n]: beyond 128 terms the sum of the two halves (the
    first a multiple of 8 long), each summed the same way; the recursion on an explicit stack
    (numba's cache does not take a recursive function)."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    depth = 64
    los = np.empty(depth, dtype=np.intp)
    ns = np.empty(depth, dtype=np.intp)
    stage = np.zeros(depth, dtype=np.intp)  # 0: left half next, 1: right half next, 2: add
    left = np.empty(depth)
    top = 0
    los[0] = lo
    ns[0] = n
    ret = 0.0
    while True:
        m = ns[top]
        if m <= 128:
            ret = _pairwise_block(a, los[top], m)
            top -= 1
            if top < 0:
                return ret
            continue
        half = m // 2
        half -= half % 8
        if stage[top] == 0:
            stage[top] = 1
            los[top + 1] = los[top]
            ns[top + 1] = half
        elif stage[top] == 1:
            left[top] = ret
            stage[top] = 2
            los[top + 1] = los[top] + half
            ns[top + 1] = m - half
        else:
            ret = left[top] + ret
            top -= 1
            if top < 0:
                return ret
            continue
        top += 1
        stage[top] = 0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _np_sum(a: np.ndarray) -> float:
    """float(np.sum(a)) of a 1-D float64 array: the identity 0.0 plus the pairwise sum."""
    # lo = int(np.intp(0)): an int64, not the literal 0, so `_pairwise_block` compiles once
    return 0.0 + _pairwise(a, int(np.intp(0)), a.shape[0])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _wrap(a: float) -> float:
    """`geometry.wrap_angle` of one angle: np.mod(a + pi, 2 pi) - pi (numba's float % is
    NumPy's floor-mod, from fmod), then -pi -> pi."""
    w = (a + np.pi) % (2.0 * np.pi) - np.pi
    return w + 2.0 * np.pi if w <= -np.pi else w


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _inputs_ok(
    at: np.ndarray,
    pose: np.ndarray,
    pos: np.ndarray,
    rho: np.ndarray,
    safety: np.ndarray,
    det: np.ndarray,
    has_det: bool,
    headings: np.ndarray,
    speeds: np.ndarray,
) -> bool:
    """`_prepare`'s inputs are finite, pose (3,), pos (K, 2), the per-neighbour arrays (K,)."""
    k_n = pos.shape[0]
    lengths = (at.shape[0], rho.shape[0], safety.shape[0], headings.shape[0], speeds.shape[0])
    if pose.shape[0] != 3 or pos.shape[1] != 2 or min(lengths) != k_n or max(lengths) != k_n:
        return False
    if has_det and det.shape[0] != k_n:
        return False
    for c in range(3):
        if not np.isfinite(pose[c]):
            return False
    for k in range(k_n):
        fin = (
            np.isfinite(pos[k, 0])
            and np.isfinite(pos[k, 1])
            and np.isfinite(rho[k])
            and np.isfinite(safety[k])
            and np.isfinite(headings[k])
            and np.isfinite(speeds[k])
            and (not has_det or np.isfinite(det[k]))
        )
        if not fin:
            return False
    return True


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _prepare(
    at: np.ndarray,
    pose: np.ndarray,
    pos: np.ndarray,
    rho: np.ndarray,
    safety: np.ndarray,
    det: np.ndarray,
    has_det: bool,
    big_r0: float,
    alpha: float,
    beta: float,
    headings: np.ndarray,
    speeds: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """`pair_avoidance` up to its cubes and exponentials, per neighbour k, from the bearings
    at = np.arctan2 of p_j - p_i. Returns the (_ROWS, K) work array (rows named above): the
    bases (d^2 - r^2 in the distance band, b^2 - phi^2 in the angular band, else 0) and the
    arguments -v, -w for NumPy, and what `_gradients` needs; and False (nothing computed)
    where an input is not finite or the per-neighbour arrays are not all of length K
    (`_inputs_ok`). One loop over the neighbours, the reference's operations for each in its
    order, whose rows are the twelve arrays `pair_avoidance` forms one after another."""
    k_n = pos.shape[0]
    out = np.zeros((_ROWS, k_n))
    if not _inputs_ok(at, pose, pos, rho, safety, det, has_det, headings, speeds):
        return out, False
    th = pose[2]
    ab = alpha * beta
    bb = beta * beta
    abb = ab - bb
    root = math.sqrt(alpha * beta)
    amb = alpha - beta
    for k in range(k_n):
        big_r = det[k] if has_det else big_r0
        rr = safety[k]
        px = pose[0] - pos[k, 0]
        py = pose[1] - pos[k, 1]
        dist_c = math.hypot(px, py)
        d = dist_c - rho[k]
        phi = _wrap(at[k] - th)
        if abs(phi) > np.pi / 2:
            phi = _wrap(phi - np.pi)
        ap = abs(phi)
        sensed = (d < big_r) and (ap < alpha) and (dist_c > 0)
        band = (d > rr) and (d < big_r)
        d2 = d * d
        v = 0.0
        if band:
            ratio = (d2 - big_r * big_r) / (d2 - rr * rr)
            v = ratio * ratio
            out[_DEN_V, k] = d2 - rr * rr
            out[_NUM_V, k] = 4.0 * (big_r * big_r - rr * rr) * (d2 - big_r * big_r)
            out[_BAND, k] = 1.0
        band_w = (ap > beta) and (ap < root)
        w = 0.0
        if band_w:
            den = bb - phi * phi
            b2 = 2.0 * (ab - phi * phi) / den
            w = b2 * b2
            out[_DEN_W, k] = den
            out[_NUM_W, k] = 16.0 * phi * abb * (ab - phi * phi)
            out[_BAND_W, k] = 1.0
        if ap == beta:
            w = np.inf
        sig = 1.0
        sigp = 0.0
        if sensed:
            t = (ap - beta) / amb
            if not math.isnan(t):  # np.clip(t, 0, 1): max(t, 0), then min(., 1)
                t = t if t > 0.0 else 0.0
                t = t if t < 1.0 else 1.0
            sig = t
            if ap > beta and ap < alpha:
                sigp = np.sign(phi) / amb
        out[_NEG_V, k] = -v
        out[_NEG_W, k] = -w
        out[_PX, k] = px
        out[_PY, k] = py
        out[_DIST, k] = dist_c
        out[_D, k] = d
        out[_V, k] = v
        out[_SIG, k] = sig
        out[_SIGP, k] = sigp
        out[_INSIDE, k] = 1.0 if (d <= rr and dist_c > 0) else 0.0
    return out, True


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _pair_gradients(
    work: np.ndarray,
    cubes: np.ndarray,
    exps: np.ndarray,
    omni: np.ndarray,
    has_omni: bool,
    saturate: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Per neighbour k: dv_ij/dp_i (K, 2), G_ij (K, 2), H_ij (K,) of (32), sigma with the ring's
    neighbours at 0 (K,), and how many are inside r, from `_prepare`'s work array."""
    k_n = work.shape[1]
    dv = np.empty((k_n, 2))
    g = np.empty((k_n, 2))
    hh = np.empty(k_n)
    sig_mod = np.empty(k_n)
    n_in = 0
    for k in range(k_n):
        px = work[_PX, k]
        py = work[_PY, k]
        dist_c = work[_DIST, k]
        dist_c2 = dist_c * dist_c
        band = work[_BAND, k] != 0.0
        grad_ok = band and dist_c2 > 0
        omega = work[_NUM_V, k] / cubes[0, k] if band else 0.0
        scale = work[_D, k] / dist_c if grad_ok else 0.0
        f = omega * scale
        dvx = f * px
        dvy = f * py
        ev = exps[0, k]
        inside = work[_INSIDE, k] != 0.0
        if inside:
            n_in += 1
            if saturate:
                ev = 0.0
        big_v = 1.0 - ev
        wp = work[_NUM_W, k] / cubes[1, k] if work[_BAND_W, k] != 0.0 else 0.0
        ew = exps[1, k]
        wp_ew = wp * ew if ew > 0 else 0.0
        sig = work[_SIG, k]
        sigp = work[_SIGP, k]
        dphx = -py / dist_c2 if grad_ok else 0.0
        dphy = px / dist_c2 if grad_ok else 0.0
        ang = big_v * (sig * wp_ew - sigp * ew)
        dist_coef = ev * (1.0 - sig * ew)
        dax = dist_coef * dvx + ang * dphx
        day = dist_coef * dvy + ang * dphy
        dv[k, 0] = dvx
        dv[k, 1] = dvy
        g[k, 0] = dax - ev * dvx
        g[k, 1] = day - ev * dvy
        hh[k] = -ang
        sig_mod[k] = 0.0 if (has_omni and omni[k]) else sig
    return dv, g, hh, sig_mod, n_in


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _gradients(
    work: np.ndarray,
    cubes: np.ndarray,
    exps: np.ndarray,
    omni: np.ndarray,
    has_omni: bool,
    saturate: bool,
    headings: np.ndarray,
    speeds: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rest of `pair_avoidance` from the cubes = work[:2] ** 3 and exps = np.exp(work[2:4])
    (`_pair_gradients`), then `switching_mode` and what `avoidance_linear` and
    `avoidance_angular` sum.

    Returns (dv_dpi (K, 2), G (Kb, 2) of the neighbours with 0 < sigma < 1, away (Kin, 2) of
    those inside r, [mode, sum_b u_j G_j . h_j, sum_b H_j]) with the sums as NumPy forms them.
    """
    k_n = work.shape[1]
    dv, g, hh, sig_mod, n_in = _pair_gradients(work, cubes, exps, omni, has_omni, saturate)
    prod = 1.0
    for k in range(k_n):
        prod = prod * sig_mod[k]
    scal = np.zeros(3)
    if prod >= 1.0:
        scal[0] = COVERAGE
    elif prod > 0.0:
        scal[0] = AVOID_FULL
    else:
        scal[0] = AVOID_LINEAR
    n_b = 0
    for k in range(k_n):
        if sig_mod[k] > 0 and sig_mod[k] < 1:
            n_b += 1
    gb = np.empty((n_b, 2))
    hb = np.empty(n_b)
    ub = np.empty(n_b)
    q = 0
    for k in range(k_n):
        if sig_mod[k] > 0 and sig_mod[k] < 1:
            gb[q, 0] = g[k, 0]
            gb[q, 1] = g[k, 1]
            hb[q] = hh[k]
            # np.sum(g * hj, axis=1): 0.0 + g_x cos + g_y sin, times u_j
            row = (0.0 + g[k, 0] * math.cos(headings[k])) + g[k, 1] * math.sin(headings[k])
            ub[q] = speeds[k] * row
            q += 1
    scal[1] = _np_sum(ub)
    scal[2] = _np_sum(hb)
    away = np.empty((n_in, 2))
    q = 0
    for k in range(k_n):
        if work[_INSIDE, k] != 0.0:
            dist_c = work[_DIST, k]
            away[q, 0] = work[_PX, k] / dist_c
            away[q, 1] = work[_PY, k] / dist_c
            q += 1
    return dv, gb, away, scal


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _active_terms(along: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v_min - v, along) over the neighbours with along != 0 (`avoidance_linear`'s active
    set, v_min its np.min: NaN if any is NaN)."""
    n_a = 0
    vmin = np.inf
    nan = False
    for k in range(along.shape[0]):
        if along[k] != 0:
            if math.isnan(v[k]):
                nan = True
            elif v[k] < vmin:
                vmin = v[k]
            n_a += 1
    if nan:
        vmin = np.nan
    x = np.empty(n_a)
    a = np.empty(n_a)
    q = 0
    for k in range(along.shape[0]):
        if along[k] != 0:
            x[q] = vmin - v[k]
            a[q] = along[k]
            q += 1
    return x, a


def _sgn(s: float) -> float:
    """float(np.sign(s)) of a float s (NaN stays NaN)."""
    if s > 0:
        return 1.0
    if s < 0:
        return -1.0
    return 0.0 if s == 0 else s


def _float64(*arrays: object) -> bool:
    """All are float64 ndarrays (any shape: `_prepare` checks the lengths)."""
    return all(type(a) is np.ndarray and a.dtype == _F8 for a in arrays)


def _covered(
    pose: np.ndarray,
    positions: np.ndarray,
    headings: np.ndarray,
    speeds: np.ndarray,
    radius: np.ndarray,
    safety: np.ndarray,
    omni: np.ndarray | None,
    detection: np.ndarray | None,
) -> bool:
    """Are the inputs plain float64 arrays of the documented shapes (omni: bool), the only ones
    the compiled passes take? (Their lengths and finiteness are checked later.)"""
    return (
        _float64(pose, positions, headings, speeds, radius, safety)
        and pose.ndim == 1
        and positions.ndim == 2
        and positions.shape[1] == 2
        and headings.ndim == 1
        and speeds.ndim == 1
        and radius.ndim == 1
        and safety.ndim == 1
        and (detection is None or (_float64(detection) and detection.ndim == 1))
        and (omni is None or (type(omni) is np.ndarray and omni.dtype == _B1 and omni.ndim == 1))
    )


def agent_control_fast(
    pose: np.ndarray,
    cov: tuple[float, float],
    positions: np.ndarray,
    headings: np.ndarray,
    speeds: np.ndarray,
    radius: np.ndarray,
    safety: np.ndarray,
    omni: np.ndarray | None,
    detection: np.ndarray | None,
    big_r: float,
    alpha: float,
    beta: float,
    saturate: bool,
    k_av: float,
    omega_max: float,
    smooth_width: float | None,
) -> tuple[float, float, int] | None:
    """`control.agent_control_reference`: the same (u_i, omega_i, mode), or None where the
    inputs are not what this covers (see the module's docstring; the caller then takes the
    reference). Plain numbers and arrays, unpacked by `control.agent_control_compiled`: the
    neighbours' fields of `control.Neighbours` (positions (K, 2) ... detection (K,) or None),
    then the law's numbers: R, alpha, beta of `AvoidanceParams` and whether it saturates
    inside r, k_av and omega_max of `ControlGains` and the width of its smooth sign (None:
    sgn). Every option of the two is covered."""
    u_cov, w_cov = cov
    if not _covered(pose, positions, headings, speeds, radius, safety, omni, detection):
        return None
    if positions.shape[0] == 0:
        return u_cov, w_cov, COVERAGE
    if omni is not None and omni.shape[0] != positions.shape[0]:
        return None
    off = pose[:2] - positions  # p_ij; the bearing is of -p_ij, as `pair_avoidance` forms it
    np.negative(off, out=off)
    at = np.arctan2(off[:, 1], off[:, 0])
    work, ok = _prepare(
        at, pose, positions, radius, safety, _NO_ARRAY if detection is None else detection,
        detection is not None, big_r, alpha, beta, headings, speeds,
    )  # fmt: skip
    if not ok:
        return None
    cubes = work[:2] ** 3  # (d^2 - r^2)^3 and (b^2 - phi^2)^3, np.power as the reference's
    exps = np.exp(work[2:4])  # e^-v, e^-w
    dv, gb, away, scal = _gradients(
        work, cubes, exps, _NO_FLAGS if omni is None else omni, omni is not None, saturate,
        headings, speeds,
    )  # fmt: skip
    mode = int(scal[0])
    if mode == COVERAGE:
        return u_cov, w_cov, mode
    theta = float(pose[2])
    h = np.array([math.cos(theta), math.sin(theta)])
    u_av = _linear(h, dv, away, work[_V], saturate, k_av, smooth_width)
    if mode == AVOID_LINEAR:
        return u_av, w_cov, mode
    return u_av, _angular(h, gb, u_av, scal, omega_max), mode


def _linear(
    h: np.ndarray,
    dv: np.ndarray,
    away: np.ndarray,
    v: np.ndarray,
    saturate: bool,
    k_av: float,
    smooth_width: float | None,
) -> float:
    """u_av of (22), as `control.avoidance_linear` forms it, from `_gradients`' dv_dpi and
    away rows and the v_ij: h = [cos theta, sin theta]."""
    if saturate and away.shape[0]:  # avoidance_linear, saturate_inside
        return k_av * float(np.sign(float(np.sum(away @ h))))
    x, a = _active_terms(dv @ h, v)
    n_a = a.shape[0]
    if n_a == 0:
        return 0.0
    if n_a == 1 and x[0] == 0.0:  # one term, e^0 = 1: the term is along itself
        s = 0.0 + float(a[0])
        s_abs = 0.0 + abs(float(a[0]))
    else:
        terms = np.exp(x) * a
        s = float(np.sum(terms))
        s_abs = float(np.sum(np.abs(terms))) if smooth_width is not None else 1.0
    if smooth_width is not None:
        return -k_av * math.tanh(s / s_abs / smooth_width)
    return -k_av * _sgn(s)


def _angular(
    h: np.ndarray, gb: np.ndarray, u_av: float, scal: np.ndarray, omega_max: float
) -> float:
    """omega_av of (32), as `control.avoidance_angular` forms it, from `_gradients`' G rows of
    the neighbours with 0 < sigma < 1 and its sums (scal[1], scal[2]): h = [cos theta, sin
    theta]."""
    if gb.shape[0] == 0:  # no neighbour with 0 < sigma < 1
        return 0.0
    gh = gb @ h
    if gh.shape[0] < 8:  # np.sum: 0.0 plus the plain loop below 8 terms
        s1 = 0.0
        for t in gh.tolist():
            s1 += t
        s1 = 0.0 + s1
    else:
        s1 = float(np.sum(gh))
    num = -u_av * s1 + float(scal[1])
    den = float(scal[2])
    if abs(num) >= omega_max * abs(den):
        if num == 0:
            return 0.0
        sign_den = 1.0 if den == 0 else math.copysign(1.0, den)
        return math.copysign(omega_max, num) * sign_den
    return num / den
