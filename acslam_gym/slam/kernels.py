"""The compiled step of the FastSLAM family: one numba kernel per equation group of the paper.

Every function here is ``@njit(cache=True)`` and written as plain loops over particles,
landmarks and observations, with the 2x2 / 3x3 algebra of one (particle, landmark) pair
spelled out in scalars. They read top to bottom like Section 2-3 of the paper:

=================================  ===========================================================
kernel                             equations
=================================  ===========================================================
:func:`predict_eq3`                Eq. 3, the odometry motion model (a draw per particle)
:func:`motion_variances_eq3`      its noise, growing with the motion driven (optional)
:func:`motion_covariance_eq3`      the covariance of that draw: the pose prior of Eq. 8-9
:func:`measurement_eq4_7`          Eq. 4 (g), Eq. 7 (H_theta), Eq. 6 (V) of one pair
:func:`pose_term_eq10`             ``H_s Sigma_s H_s^T`` with Eq. 10's H_s
:func:`log_likelihood_eq5`         log of Eq. 5
:func:`in_gate`                    the CESLAM / ACSLAM gate: Eq. 4 inside range and FOV
:func:`associate_eq5`              joint maximum-likelihood association: chi-square gate,
                                   one observation per landmark, new-landmark threshold
:func:`proposal_eq8_9`             Eq. 8-9 (Kalman form), one measurement
:func:`sample_pose_eq8_9`          a draw from the Eq. 8-9 Gaussian (FastSLAM 2.0, CESLAM)
:func:`landmark_update_eq11_13`    the landmark EKF, Eq. 11-13
:func:`init_landmark`              a new landmark: the inverse of g
:func:`normalise_weights`          importance weights (Eq. 10 / 12 accumulated in log form)
:func:`ess_eq14_15`                effective sample size
:func:`population_eq16`            ACSLAM's next population P
:func:`low_variance_resample`      systematic resampling
=================================  ===========================================================

:func:`step_unknown` and :func:`step_known` run one filter step from these (the four filters
differ only in flags, see :mod:`.filters`); :func:`resample_particles` makes the next
generation. :func:`filter_step` is a step as called from Python (input selection, room
check, the draws, the step, in one call on the filter's :class:`FilterState`), and
:func:`filter_log` a whole recorded log in one call. Randomness: the equation kernels take
standard-normal and uniform draws as arguments; only :func:`filter_step` and
:func:`filter_log` draw them, from the caller's ``numpy.random.Generator`` and in a fixed
order, so a seeded run is the same bit for bit in every process, stepped or over a log.

Kernels that allocate no array are compiled with ``_nrt=False``: numba then emits no
reference counting in them. With it, every array argument of a call that is not inlined
costs an atomic increment on entry and an atomic decrement on exit; on the per-particle
path (proposal, landmark update, existence, dirty slots, ...) that was about 40 % of a
CESLAM / ACSLAM step and 27 % of a FastSLAM 2.0 step on the Table 1 runs (see
docs/reference/filters.md, "Cost of a step"). Only the kernels that allocate (scratch of
the step, the assignment solver, the spatial index query) keep it.

Operation counters (``counters``, int64 (4,)): ``[PAIR_EVALS]`` (particle, landmark) pairs
on which Eq. 4-7 were evaluated for association or weighting, ``[GATE_TESTS]`` gate tests
(CESLAM / ACSLAM), ``[PARTICLE_STEPS]`` particles stepped, ``[LANDMARK_UPDATES]`` Eq. 11-13
updates.
"""

from __future__ import annotations

import logging
import math
import os
from types import SimpleNamespace

import numpy as np

try:
    from numba import config as numba_config
    from numba import njit
    from numba.core import types as nb
    from numba.experimental import structref
except ImportError as exc:  # pragma: no cover - numba is a declared dependency
    raise ImportError(
        "acslam_gym.slam needs numba (>= 0.68) to compile its filter kernels; install it with "
        "`pip install 'numba>=0.68'` (it ships wheels for Linux, macOS and Windows on x86-64 "
        f"and arm64): {exc}"
    ) from exc

logger = logging.getLogger(__name__)

#: Predicted ranges are clamped to this (m) before dividing by them, so a particle sitting
#: exactly on a landmark gives large but finite Jacobians instead of NaN.
MIN_RANGE = 1e-6
#: Floor on 2x2 determinants (V is at least R, so this only guards round-off).
MIN_DET = 1e-300
LOG_2PI = math.log(2.0 * math.pi)
TWO_PI = 2.0 * math.pi

PAIR_EVALS, GATE_TESTS, PARTICLE_STEPS, LANDMARK_UPDATES = 0, 1, 2, 3
COUNTER_NAMES = ("pair_evaluations", "gate_tests", "particle_steps", "landmark_updates")
#: Resamplings between two checks for dirty slots that became identical in every row.
CLEAN_CHECK_EVERY = 8
#: The provisional-landmark decay (:func:`existence_sweep`) visits a particle's newest
#: slots only, this many: the cost of a step stays independent of the map's size.
DECAY_WINDOW = 128


@njit(cache=True)
def wrap(a: float) -> float:
    """An angle wrapped to (-pi, pi]."""
    return math.pi - ((math.pi - a) % TWO_PI)


# -- Eq. 3: motion model -----------------------------------------------------------------


@njit(cache=True)
def compose_eq3(x, y, th, dx, dy, dth):
    """A robot-frame increment (dx, dy, dth) applied to the pose (x, y, th)."""
    c = math.cos(th)
    s = math.sin(th)
    return x + c * dx - s * dy, y + s * dx + c * dy, wrap(th + dth)


@njit(cache=True, _nrt=False)
def predict_eq3(poses, n, odometry, sd, eps):
    """Eq. 3, ``s_t^m ~ p(s_t | s_{t-1}^m, u_t)``, for particles ``0..n-1`` in place: the
    increment ``u_t`` plus ``sd * eps[m]`` (``eps`` standard normal draws (n, 3); an empty
    ``eps`` means the noise-free prediction) composed with each pose."""
    for m in range(n):
        if eps.shape[0]:
            dx = eps[m, 0] * sd[0] + odometry[0]
            dy = eps[m, 1] * sd[1] + odometry[1]
            dth = eps[m, 2] * sd[2] + odometry[2]
        else:
            dx, dy, dth = odometry[0], odometry[1], odometry[2]
        poses[m, 0], poses[m, 1], poses[m, 2] = compose_eq3(
            poses[m, 0], poses[m, 1], poses[m, 2], dx, dy, dth)


@njit(cache=True, _nrt=False)
def motion_variances_eq3(odometry, base, per_m, per_rad, var, sd):
    """The Eq. 3 increment noise of a step whose noise grows with the motion driven (an
    odometry motion model): per component ``var = base + per_m * |(dx, dy)| + per_rad *
    |dtheta|`` of the increment ``odometry`` (variances add along the path, so the model
    does not depend on the step length), into ``var`` (3,) and its square root ``sd``."""
    dist = math.sqrt(odometry[0] * odometry[0] + odometry[1] * odometry[1])
    turn = abs(odometry[2])
    for i in range(3):
        var[i] = base[i] + per_m[i] * dist + per_rad[i] * turn
        sd[i] = math.sqrt(var[i])


@njit(cache=True, inline="always", _nrt=False)
def motion_covariance_eq3(th, var, out):
    """World-frame covariance of the Eq. 3 draw around its mean, into ``out`` (3, 3):
    ``R(th) diag(var_dx, var_dy) R(th)^T`` for (x, y), ``var_dtheta`` for the heading (the
    pose prior ``Sigma_{s_t, t-1}`` of Eq. 8-9)."""
    if var[0] == var[1]:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = var[0], 0.0, 0.0, var[0]
    else:
        c = math.cos(th)
        s = math.sin(th)
        out[0, 0] = c * c * var[0] + s * s * var[1]
        out[0, 1] = c * s * (var[0] - var[1])
        out[1, 0] = out[0, 1]
        out[1, 1] = s * s * var[0] + c * c * var[1]
    out[0, 2] = out[1, 2] = out[2, 0] = out[2, 1] = 0.0
    out[2, 2] = var[2]


# -- Eq. 4-7 and 10: measurement model and Jacobians -------------------------------------


@njit(cache=True)
def measurement_eq4_7(x, y, th, lx, ly, s00, s01, s11, r00, r11):
    """Eq. 4, 7 and 6 of landmark (lx, ly) with covariance [[s00, s01], [s01, s11]] seen from
    pose (x, y, th) with measurement noise R = diag(r00, r11).

    Returns ``(range, bearing, h00, h01, h10, h11, v00, v01, v11)``: the predicted
    measurement g (Eq. 4; the bearing unwrapped), ``H_theta = [[dx/r, dy/r], [-dy/q,
    dx/q]]`` (Eq. 7; Eq. 10's ``H_s = [-H_theta | (0, -1)^T]``) and
    ``V = H_theta Sigma H_theta^T + R`` (Eq. 6).
    """
    dx = lx - x
    dy = ly - y
    q = max(dx * dx + dy * dy, MIN_RANGE * MIN_RANGE)
    r = math.sqrt(q)
    h00 = dx / r
    h01 = dy / r
    h10 = -dy / q
    h11 = dx / q
    a0 = h00 * s00 + h01 * s01  # rows of H_theta Sigma
    a1 = h00 * s01 + h01 * s11
    b0 = h10 * s00 + h11 * s01
    b1 = h10 * s01 + h11 * s11
    v00 = a0 * h00 + a1 * h01 + r00
    v01 = a0 * h10 + a1 * h11
    v11 = b0 * h10 + b1 * h11 + r11
    return r, math.atan2(dy, dx) - th, h00, h01, h10, h11, v00, v01, v11


@njit(cache=True)
def pose_term_eq10(h00, h01, h10, h11, p):
    """``H_s Sigma_s H_s^T`` (00, 01, 11) with Eq. 10's ``H_s = [[-h00, -h01, 0], [-h10,
    -h11, -1]]`` and the pose covariance ``p`` (3, 3)."""
    a0, a1 = -h00, -h01
    b0, b1, b2 = -h10, -h11, -1.0
    pa0 = p[0, 0] * a0 + p[0, 1] * a1
    pa1 = p[1, 0] * a0 + p[1, 1] * a1
    pb0 = p[0, 0] * b0 + p[0, 1] * b1 + p[0, 2] * b2
    pb1 = p[1, 0] * b0 + p[1, 1] * b1 + p[1, 2] * b2
    pb2 = p[2, 0] * b0 + p[2, 1] * b1 + p[2, 2] * b2
    return a0 * pa0 + a1 * pa1, a0 * pb0 + a1 * pb1, b0 * pb0 + b1 * pb1 + b2 * pb2


@njit(cache=True)
def log_likelihood_eq5(n0, n1, a, b, c):
    """log of Eq. 5, ``-1/2 nu^T V^-1 nu - 1/2 log |2 pi V|``, of the innovation (n0, n1)
    with covariance V = [[a, b], [b, c]]."""
    det = max(a * c - b * b, MIN_DET)
    d2 = (c * n0 * n0 - 2.0 * b * n0 * n1 + a * n1 * n1) / det
    return -0.5 * (d2 + math.log(det)) - LOG_2PI


@njit(cache=True)
def gaussian_eq5(a, b, c):
    """The parts of Eq. 5 that do not depend on the innovation, for V = [[a, b], [b, c]]:
    ``(V^-1 00, 01, 11, -1/2 log |2 pi V|)``; see :func:`log_likelihood_from_eq5`."""
    det = max(a * c - b * b, MIN_DET)
    return c / det, -b / det, a / det, -0.5 * math.log(det) - LOG_2PI


@njit(cache=True)
def log_likelihood_from_eq5(n0, n1, i00, i01, i11, log_norm):
    """log Eq. 5 of the innovation (n0, n1) from :func:`gaussian_eq5` (the same value as
    :func:`log_likelihood_eq5`; the pair's part is computed once for all observations)."""
    return log_norm - 0.5 * (i00 * n0 * n0 + 2.0 * i01 * n0 * n1 + i11 * n1 * n1)


@njit(cache=True)
def in_gate(x, y, cos_th, sin_th, lx, ly, max_range, half_fov):
    """The CESLAM / ACSLAM gate: True when Eq. 4 of (lx, ly) from the pose lies within
    ``max_range`` and ``|bearing| <= half_fov``, tested without its sqrt and atan2
    (``|d|^2 <= max_range^2`` and ``h . d >= |d| cos(half_fov)``)."""
    return in_sector(x, y, cos_th, sin_th, lx, ly, max_range, half_fov, gate_cos2(half_fov))


@njit(cache=True)
def gate_cos2(half_fov):
    """``cos(half_fov)^2``, the constant of :func:`in_sector` (once per step, not per
    landmark)."""
    return math.cos(half_fov) ** 2


@njit(cache=True)
def in_sector(x, y, cos_th, sin_th, lx, ly, max_range, half_fov, cos2):
    """:func:`in_gate` with ``cos2 = gate_cos2(half_fov)`` given."""
    dx = lx - x
    dy = ly - y
    q = dx * dx + dy * dy
    if q > max_range * max_range:
        return False
    if half_fov >= math.pi:
        return True
    along = cos_th * dx + sin_th * dy
    if half_fov <= 0.5 * math.pi:
        return along >= 0.0 and along * along >= q * cos2
    return along >= 0.0 or along * along <= q * cos2


# -- Eq. 5: maximum-likelihood association ------------------------------------------------

#: ``match[j]`` of an observation that makes a new landmark / that is rejected (an outlier,
#: or an observation that lost its landmark to another of the step).
NEW_LANDMARK, REJECTED = -1, -2


@njit(cache=True)
def mahalanobis_eq5(n0, n1, i00, i01, i11):
    """``nu^T V^-1 nu`` of the innovation (n0, n1), V^-1 from :func:`gaussian_eq5`: the
    squared Mahalanobis distance in the exponent of Eq. 5."""
    return i00 * n0 * n0 + 2.0 * i01 * n0 * n1 + i11 * n1 * n1


@njit(cache=True)
def match_gain(ll, d2, j, c, log_p0, gate_d2):
    """The gain ``log(Eq. 5 / p0)`` of matching observation j to candidate c, or -inf when
    the pair is outside the chi-square gate (``d2 > gate_d2``) or below p0."""
    if d2[j, c] <= gate_d2 and ll[j, c] > log_p0:
        return ll[j, c] - log_p0
    return -math.inf


@njit(cache=True)
def assignment_scratch(n_obs, n_cand):
    """Scratch of :func:`joint_assignment` for up to ``n_obs`` observations and ``n_cand``
    candidates: the admissible columns, the cost matrix, the row -> column answer and the
    potentials, owners, paths, minima and marks of :func:`hungarian_min_cost`."""
    width = n_cand + n_obs + 1
    return (np.empty(n_cand, np.int64), np.empty((n_obs, width)), np.empty(n_obs, np.int64),
            np.empty(width), np.empty(width), np.empty(width, np.int64),
            np.empty(width, np.int64), np.empty(width), np.empty(width, np.bool_))


@njit(cache=True, _nrt=False)
def hungarian_min_cost(cost, n_rows, n_cols, row_col, scratch):
    """Kuhn-Munkres with potentials (Jonker-Volgenant style, O(n^2 m)): the assignment of
    each row ``0..n_rows-1`` to a distinct column of ``cost`` (n_rows <= n_cols) of least
    total cost, into ``row_col`` (``scratch`` from :func:`assignment_scratch`)."""
    inf = math.inf
    u, v, owner, way, min_v, used = scratch[3:]
    for i in range(n_rows + 1):
        u[i] = 0.0
    for j in range(n_cols + 1):
        v[j] = 0.0
        owner[j] = 0  # owner[col] = row (1-based), 0 = free
        way[j] = 0
    for i in range(1, n_rows + 1):
        owner[0] = i
        j0 = 0
        for j in range(n_cols + 1):
            min_v[j] = inf
            used[j] = False
        while True:
            used[j0] = True
            i0 = owner[j0]
            delta = inf
            j1 = 0
            for j in range(1, n_cols + 1):
                if not used[j]:
                    cur = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < min_v[j]:
                        min_v[j] = cur
                        way[j] = j0
                    if min_v[j] < delta:
                        delta = min_v[j]
                        j1 = j
            for j in range(n_cols + 1):
                if used[j]:
                    u[owner[j]] += delta
                    v[j] -= delta
                else:
                    min_v[j] -= delta
            j0 = j1
            if owner[j0] == 0:
                break
        while j0 != 0:
            j1 = way[j0]
            owner[j0] = owner[j1]
            j0 = j1
    for j in range(1, n_cols + 1):
        if owner[j] > 0:
            row_col[owner[j] - 1] = j - 1


@njit(cache=True, _nrt=False)
def joint_assignment(ll, d2, n_obs, n_cand, log_p0, gate_d2, match, scratch):
    """The one-to-one assignment of observations to candidates (or to none) with the
    largest total gain (:func:`match_gain`), i.e. the largest joint likelihood of the step,
    into ``match`` (-1: none). A minimum-cost assignment (:func:`hungarian_min_cost`) of
    the observations to the candidates they can match plus one "no match" column per
    observation (cost 0 for its own, prohibitive for the others). ``scratch`` from
    :func:`assignment_scratch`."""
    cols, cost, row_col = scratch[0], scratch[1], scratch[2]
    n_cols = 0
    total = 1.0
    for c in range(n_cand):
        admissible = False
        for j in range(n_obs):
            g = match_gain(ll, d2, j, c, log_p0, gate_d2)
            if g > 0.0:
                admissible = True
                total += g
        if admissible:
            cols[n_cols] = c
            n_cols += 1
    width = n_cols + n_obs
    for j in range(n_obs):
        for k in range(n_cols):
            g = match_gain(ll, d2, j, cols[k], log_p0, gate_d2)
            cost[j, k] = -g if g > 0.0 else total
        for k in range(n_obs):
            cost[j, n_cols + k] = 0.0 if k == j else total
    hungarian_min_cost(cost, n_obs, width, row_col, scratch)
    for j in range(n_obs):
        k = row_col[j]
        match[j] = cols[k] if k < n_cols and cost[j, k] < 0.0 else -1


@njit(cache=True, inline="always", _nrt=False)
def associate_eq5(ll, d2, n_obs, n_cand, log_p0, gate_d2, new_d2, owner, match, best,
                  scratch):
    """Data association of a particle's step: observations ``j < n_obs`` against candidates
    ``c < n_cand`` with log Eq. 5 ``ll`` (J, C) and Mahalanobis distance^2 ``d2`` (J, C).

    1. Gate: j may match c only when ``d2[j, c] <= gate_d2`` (the chi-square gate) and the
       likelihood exceeds p0 (:func:`match_gain`).
    2. Mutual exclusion, solved jointly: the one-to-one assignment with the largest joint
       likelihood ``sum ll[j, match[j]] + (unmatched) log p0``. When every observation's
       best gated candidate is its own, that is the answer; otherwise
       :func:`joint_assignment` solves it exactly.
    3. New landmark or outlier: an unmatched observation is ``NEW_LANDMARK`` when its d^2 to
       every candidate exceeds ``new_d2``, else ``REJECTED``.

    ``match[j]`` is the candidate or one of those codes; ``best[j]`` the log-likelihood the
    observation adds to the weight (``ll`` of its match, else ``log_p0``). ``owner`` (C,)
    int64 scratch, ``scratch`` that of :func:`joint_assignment`
    (:func:`assignment_scratch`). Ties between candidates go to the first."""
    for c in range(n_cand):
        owner[c] = -1
    conflict = False
    for j in range(n_obs):
        top = 0.0
        col = -1
        for c in range(n_cand):
            g = match_gain(ll, d2, j, c, log_p0, gate_d2)
            if g > top:
                top = g
                col = c
        match[j] = col
        if col >= 0:
            if owner[col] >= 0:
                conflict = True
            owner[col] = j
    if conflict:
        joint_assignment(ll, d2, n_obs, n_cand, log_p0, gate_d2, match, scratch)
    for j in range(n_obs):
        c = match[j]
        if c >= 0:
            best[j] = ll[j, c]
            continue
        nearest = math.inf
        for c in range(n_cand):
            nearest = min(nearest, d2[j, c])
        match[j] = NEW_LANDMARK if nearest > new_d2 else REJECTED
        best[j] = log_p0


# -- Eq. 8-9: the proposal ---------------------------------------------------------------


@njit(cache=True, inline="always", _nrt=False)
def proposal_eq8_9(mean, cov, s0, h00, h01, h10, h11, n0, n1, v00, v01, v11, full=True):
    """Eq. 8-9 for one measurement, in place on the pose Gaussian (``mean`` (3,), ``cov``
    (3, 3)); returns the log-likelihood of the measurement under it (the weight "that
    includes the motion noise"). With ``full=False`` only the mean moves (Eq. 9) and 0.0 is
    returned: ACSLAM's last match of a step, whose pose is the mean (nothing reads the
    covariance) and whose weight is Eq. 5 of the association.

    H_s (Eq. 10, from H_theta) and the innovation (n0, n1) are linearised at ``s0``; the
    innovation at the current mean is ``nu - H_s (mean - s0)``. The Kalman form
    ``K = Sigma H^T S^-1``, ``S = H Sigma H^T + V``, ``mu += K nu``, ``Sigma -= K S K^T``
    equals the paper's information form ``Sigma = (H^T V^-1 H + Sigma^-1)^-1``,
    ``mu = Sigma H^T V^-1 nu + s_hat`` and never inverts Sigma (zero motion noise works).
    """
    a0, a1 = -h00, -h01  # H_s, Eq. 10
    b0, b1, b2 = -h10, -h11, -1.0
    d0 = mean[0] - s0[0]
    d1 = mean[1] - s0[1]
    d2 = wrap(mean[2] - s0[2])
    e0 = n0 - (a0 * d0 + a1 * d1)
    e1 = wrap(n1 - (b0 * d0 + b1 * d1 + b2 * d2))
    # Sigma H^T, (3, 2): column p = Sigma (a0, a1, 0), column q = Sigma (b0, b1, b2)
    p0 = cov[0, 0] * a0 + cov[0, 1] * a1
    p1 = cov[1, 0] * a0 + cov[1, 1] * a1
    p2 = cov[2, 0] * a0 + cov[2, 1] * a1
    q0 = cov[0, 0] * b0 + cov[0, 1] * b1 + cov[0, 2] * b2
    q1 = cov[1, 0] * b0 + cov[1, 1] * b1 + cov[1, 2] * b2
    q2 = cov[2, 0] * b0 + cov[2, 1] * b1 + cov[2, 2] * b2
    s00 = a0 * p0 + a1 * p1 + v00  # S = H Sigma H^T + V
    s01 = a0 * q0 + a1 * q1 + v01
    s11 = b0 * q0 + b1 * q1 + b2 * q2 + v11
    det = max(s00 * s11 - s01 * s01, MIN_DET)
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    # K = Sigma H^T S^-1, rows k0 / k1 per pose component
    k00, k01 = p0 * i00 + q0 * i01, p0 * i01 + q0 * i11
    k10, k11 = p1 * i00 + q1 * i01, p1 * i01 + q1 * i11
    k20, k21 = p2 * i00 + q2 * i01, p2 * i01 + q2 * i11
    mean[0] += k00 * e0 + k01 * e1  # mu += K nu
    mean[1] += k10 * e0 + k11 * e1
    mean[2] = wrap(mean[2] + k20 * e0 + k21 * e1)
    if not full:
        return 0.0
    # Sigma -= K S K^T = K (Sigma H^T)^T, kept symmetric
    c00 = cov[0, 0] - (k00 * p0 + k01 * q0)
    c11 = cov[1, 1] - (k10 * p1 + k11 * q1)
    c22 = cov[2, 2] - (k20 * p2 + k21 * q2)
    c01 = 0.5 * ((cov[0, 1] - (k00 * p1 + k01 * q1)) + (cov[1, 0] - (k10 * p0 + k11 * q0)))
    c02 = 0.5 * ((cov[0, 2] - (k00 * p2 + k01 * q2)) + (cov[2, 0] - (k20 * p0 + k21 * q0)))
    c12 = 0.5 * ((cov[1, 2] - (k10 * p2 + k11 * q2)) + (cov[2, 1] - (k20 * p1 + k21 * q1)))
    cov[0, 0], cov[1, 1], cov[2, 2] = c00, c11, c22
    cov[0, 1] = cov[1, 0] = c01
    cov[0, 2] = cov[2, 0] = c02
    cov[1, 2] = cov[2, 1] = c12
    return log_likelihood_eq5(e0, e1, s00, s01, s11)


@njit(cache=True, _nrt=False)
def cholesky3(a, out):
    """Lower Cholesky factor of a symmetric positive SEMI-definite (3, 3) matrix; a zero
    pivot (zero noise) gives a zero column, so a draw from a degenerate Gaussian is its
    mean."""
    out[0, 1] = out[0, 2] = out[1, 2] = 0.0
    for j in range(3):
        d = a[j, j]
        for k in range(j):
            d -= out[j, k] * out[j, k]
        ljj = math.sqrt(max(d, 0.0))
        out[j, j] = ljj
        for i in range(j + 1, 3):
            v = a[i, j]
            for k in range(j):
                v -= out[i, k] * out[j, k]
            out[i, j] = v / ljj if ljj > 0.0 else 0.0


@njit(cache=True, _nrt=False)
def sample_pose_eq8_9(mean, cov, eps, chol, out):
    """A draw ``mean + L eps`` from N(mean, cov) (FastSLAM 2.0 / CESLAM sample their pose
    from the Eq. 8-9 Gaussian); ``eps`` (3,) standard normal, ``chol`` a (3, 3) scratch."""
    cholesky3(cov, chol)
    for i in range(3):
        acc = mean[i]
        for k in range(i + 1):
            acc += chol[i, k] * eps[k]
        out[i] = acc
    out[2] = wrap(out[2])


# -- Eq. 11-13: landmark EKF -----------------------------------------------------------


@njit(cache=True, inline="always", _nrt=False)
def landmark_update_eq11_13(mu, sigma, m, k, n0, n1, h00, h01, h10, h11, v00, v01, v11,
                            r00, r11):
    """Eq. 11-13 for landmark k of particle m, in place: ``K = Sigma H^T V^-1`` (Eq. 11),
    ``mu += K nu`` (Eq. 12), ``Sigma = (I - K H) Sigma`` (Eq. 13) in the Joseph form
    ``(I - K H) Sigma (I - K H)^T + K R K^T`` (equal in exact arithmetic; it keeps Sigma
    symmetric positive definite under round-off)."""
    s00, s01, s11 = sigma[m, k, 0, 0], sigma[m, k, 0, 1], sigma[m, k, 1, 1]
    det = max(v00 * v11 - v01 * v01, MIN_DET)
    w00, w01, w11 = v11 / det, -v01 / det, v00 / det  # V^-1
    # Sigma H^T
    c00 = s00 * h00 + s01 * h01
    c01 = s00 * h10 + s01 * h11
    c10 = s01 * h00 + s11 * h01
    c11 = s01 * h10 + s11 * h11
    k00 = c00 * w00 + c01 * w01  # Eq. 11
    k01 = c00 * w01 + c01 * w11
    k10 = c10 * w00 + c11 * w01
    k11 = c10 * w01 + c11 * w11
    mu[m, k, 0] += k00 * n0 + k01 * n1  # Eq. 12
    mu[m, k, 1] += k10 * n0 + k11 * n1
    a00 = 1.0 - (k00 * h00 + k01 * h10)  # I - K H
    a01 = -(k00 * h01 + k01 * h11)
    a10 = -(k10 * h00 + k11 * h10)
    a11 = 1.0 - (k10 * h01 + k11 * h11)
    t00 = a00 * s00 + a01 * s01  # (I - K H) Sigma
    t01 = a00 * s01 + a01 * s11
    t10 = a10 * s00 + a11 * s01
    t11 = a10 * s01 + a11 * s11
    n00 = t00 * a00 + t01 * a01 + k00 * k00 * r00 + k01 * k01 * r11  # Eq. 13, Joseph form
    n01 = t00 * a10 + t01 * a11 + k00 * k10 * r00 + k01 * k11 * r11
    n10 = t10 * a00 + t11 * a01 + k10 * k00 * r00 + k11 * k01 * r11
    n11 = t10 * a10 + t11 * a11 + k10 * k10 * r00 + k11 * k11 * r11
    sigma[m, k, 0, 0] = n00
    sigma[m, k, 0, 1] = sigma[m, k, 1, 0] = 0.5 * (n01 + n10)
    sigma[m, k, 1, 1] = n11


@njit(cache=True, _nrt=False)
def init_landmark(mu, sigma, m, k, x, y, th, z_range, z_bearing, r00, r11):
    """A new landmark k of particle m from a measurement (the inverse of g, Eq. 4):
    ``mu = (x + r cos phi, y + r sin phi)``, ``Sigma = G R G^T`` with ``G = d mu / d z =
    [[cos phi, -r sin phi], [sin phi, r cos phi]]``, ``phi = th + bearing``."""
    phi = th + z_bearing
    c = math.cos(phi)
    s = math.sin(phi)
    mu[m, k, 0] = x + z_range * c
    mu[m, k, 1] = y + z_range * s
    g01 = -z_range * s
    g11 = z_range * c
    sigma[m, k, 0, 0] = c * c * r00 + g01 * g01 * r11
    sigma[m, k, 0, 1] = sigma[m, k, 1, 0] = c * s * r00 + g01 * g11 * r11
    sigma[m, k, 1, 1] = s * s * r00 + g11 * g11 * r11


# -- landmark existence (log odds) -------------------------------------------------------


@njit(cache=True, inline="always", _nrt=False)
def existence_hit(exist, m, k, hit, top):
    """Landmark k of particle m was re-observed: its existence log odds rise by ``hit``, at
    most to ``top`` (a preloaded landmark, +inf, stays certain)."""
    if exist[m, k] < top:
        exist[m, k] = min(exist[m, k] + hit, top)


@njit(cache=True, _nrt=False)
def remove_landmark(mu, sigma, n_obs_lm, exist, count, m, k):
    """Remove landmark k of particle m: the particle's last landmark moves into slot k."""
    last = count[m] - 1
    if k != last:
        mu[m, k, 0], mu[m, k, 1] = mu[m, last, 0], mu[m, last, 1]
        for a in range(2):
            for b in range(2):
                sigma[m, k, a, b] = sigma[m, last, a, b]
        n_obs_lm[m, k] = n_obs_lm[m, last]
        exist[m, k] = exist[m, last]
    count[m] = last


@njit(cache=True, inline="always", _nrt=False)
def existence_misses(mu, exist, m, x, y, th, slot_of, n_c, d2, match, n_z, new_d2, miss,
                     view_range, view_half_fov):
    """The existence log odds of the candidates of particle m's step that no observation
    explains (none matched it, and no observation the step rejected lies within ``new_d2``
    of it: an observation matched to another landmark is that landmark's) and that are
    predicted inside the sensor's view (``view_range``, ``view_half_fov``) from the final
    pose (x, y, th): each falls by ``miss`` (:func:`existence_sweep` then removes those
    below the threshold). So of two copies of one landmark, the one the assignment does not
    choose loses existence."""
    cos_th, sin_th = math.cos(th), math.sin(th)
    view_cos2 = gate_cos2(view_half_fov)
    for ci in range(n_c):
        seen = False
        for j in range(n_z):
            if match[j] == ci or (match[j] == REJECTED and d2[j, ci] <= new_d2):
                seen = True
        if seen:
            continue
        k = slot_of[ci]
        if in_sector(x, y, cos_th, sin_th, mu[m, k, 0], mu[m, k, 1], view_range,
                     view_half_fov, view_cos2):
            exist[m, k] -= miss


@njit(cache=True, inline="always")
def existence_sweep(exist, count, m, decay, remove, slot_of, n_c, doomed, dirty, written,
                    dirty_list, n_dirty):
    """After the misses of particle m's step: its provisional landmarks (existence log odds
    <= 0, never re-observed more often than missed; a landmark made this step included)
    among its newest ``DECAY_WINDOW`` slots lose ``decay``, so one that is never seen
    again, in view or not, is removed after about ``-remove / decay`` steps with
    observations. New landmarks are appended, so the newest slots hold the provisional
    ones, and the sweep's cost does not grow with the map. Returns the number of landmarks
    now below ``remove`` (decayed, or missed: the step's candidates ``slot_of[:n_c]``),
    their slots (ascending) in ``doomed``."""
    lo = max(count[m] - DECAY_WINDOW, 0)
    n_doomed = 0
    for ci in range(n_c):  # missed landmarks below the window
        k = slot_of[ci]
        if k < lo and exist[m, k] < remove:
            doomed[n_doomed] = k
            n_doomed += 1
    for a in range(1, n_doomed):  # ascending (insertion sort of a few slots)
        k = doomed[a]
        b = a - 1
        while b >= 0 and doomed[b] > k:
            doomed[b + 1] = doomed[b]
            b -= 1
        doomed[b + 1] = k
    for k in range(lo, count[m]):
        if exist[m, k] <= 0.0 and decay > 0.0:
            exist[m, k] -= decay
            mark_dirty(dirty, written, dirty_list, n_dirty, k)
        if exist[m, k] < remove:
            doomed[n_doomed] = k
            n_doomed += 1
    return n_doomed


# -- weights, Eq. 14-16, resampling ---------------------------------------------------


@njit(cache=True, _nrt=False)
def normalise_weights(log_w, n, out_log_w, out_w):
    """Normalised log weights and weights of particles ``0..n-1``, computed stably in log
    space. If no weight is usable (all -inf, or NaN / +inf) they are reset to uniform: the
    step carried no information to tell the particles apart."""
    top = -math.inf
    bad = False
    for m in range(n):
        v = log_w[m]
        if math.isnan(v) or v == math.inf:
            bad = True
        elif v > top:
            top = v
    if bad or top == -math.inf:
        for m in range(n):
            out_log_w[m] = -math.log(n)
            out_w[m] = 1.0 / n
        return
    total = 0.0
    for m in range(n):
        out_w[m] = math.exp(log_w[m] - top)
        total += out_w[m]
    shift = top + math.log(total)
    for m in range(n):
        out_log_w[m] = log_w[m] - shift
        out_w[m] = out_w[m] / total


@njit(cache=True, _nrt=False)
def ess_eq14_15(w, n):
    """Eq. 14-15, ``ESS = M / (1 + cv^2)`` with ``cv^2 = (1/M) sum (M w_i - 1)^2``; for
    normalised weights that is ``1 / sum w_i^2``, clipped to [1, M]."""
    acc = 0.0
    for m in range(n):
        acc += w[m] * w[m]
    return min(max(1.0 / acc, 1.0), float(n))


@njit(cache=True)
def population_eq16(ess, m_current, m_min, m_max):
    """Eq. 16, ``P = M_max + ESS * slope``, ``slope = -(M_max - M_min) / E`` with E = M,
    rounded half up and clipped to [M_min, M_max]."""
    if m_current <= 0:
        return m_max
    slope = -(m_max - m_min) / float(m_current)
    p = math.floor(m_max + ess * slope + 0.5)
    return int(min(max(p, m_min), m_max))


@njit(cache=True, _nrt=False)
def low_variance_resample(w, n, n_out, u, idx):
    """Systematic resampling: ``idx[k]`` is the particle whose slice of the cumulative
    weights holds the pointer ``(u + k) / n_out`` (``u`` one uniform draw in [0, 1)).
    Zero-weight particles are never chosen; the indices come out sorted."""
    total = 0.0
    for m in range(n):
        total += w[m]
    cum = w[0] / total
    i = 0
    for k in range(n_out):
        pointer = (u + k) / n_out
        while pointer > cum and i < n - 1:
            i += 1
            cum += w[i] / total
        idx[k] = i


@njit(cache=True, _nrt=False)
def weigh(log_w, n, out_log_w, out_w):
    """Normalised weights of the step and their ESS (Eq. 14-15)."""
    normalise_weights(log_w, n, out_log_w, out_w)
    return ess_eq14_15(out_w, n)


@njit(cache=True, _nrt=False)
def largest_count(count, n):
    """The largest landmark count of particles ``0..n-1``."""
    top = 0
    for m in range(n):
        top = max(top, count[m])
    return top


# -- the particle set's bookkeeping ---------------------------------------------------


@njit(cache=True, inline="always", _nrt=False)
def mark_dirty(dirty, written, dirty_list, n_dirty, k):
    """Slot k was written: its copies may now differ between particles."""
    written[k] = True
    if not dirty[k]:
        dirty[k] = True
        dirty_list[n_dirty[0]] = k
        n_dirty[0] += 1


@njit(cache=True)
def resample_particles(idx, n_out, poses, count, mu, sigma, n_obs, dirty, written,
                       dirty_list, n_dirty, resamples, exist):
    """The next generation: row r becomes a copy of particle ``idx[r]`` (rows past
    ``n_out``, kept for a later larger population, copy ``idx[0]``).

    Only the dirty slots of the maps are copied: a clean slot holds bit-identical values in
    every row, so copying it would not change a byte. Every :data:`CLEAN_CHECK_EVERY`
    resamplings, dirty slots not written since the last check and now identical in every
    row are marked clean (:func:`clean_check`). The result is that of copying whole maps,
    at a cost that follows the landmarks recently touched, not the map size. Each column
    goes through a scratch column, since a row may be the ancestor of another; for sorted
    ancestors (low-variance resampling's) :func:`resample_sorted` needs none.
    """
    rows = poses.shape[0]
    src = np.empty(rows, np.int64)
    for r in range(rows):
        src[r] = idx[r] if r < n_out else idx[0]
    # each column through a scratch column: a row may be the ancestor of another
    col = np.empty((rows, 7))
    col_n = np.empty(rows, np.int64)
    for r in range(rows):
        col[r, 0], col[r, 1], col[r, 2] = poses[src[r], 0], poses[src[r], 1], poses[src[r], 2]
        col_n[r] = count[src[r]]
    for r in range(rows):
        poses[r, 0], poses[r, 1], poses[r, 2] = col[r, 0], col[r, 1], col[r, 2]
        count[r] = col_n[r]
    nd = n_dirty[0]
    for d in range(nd):
        k = dirty_list[d]
        for r in range(rows):
            a = src[r]
            col[r, 0], col[r, 1] = mu[a, k, 0], mu[a, k, 1]
            col[r, 2], col[r, 3] = sigma[a, k, 0, 0], sigma[a, k, 0, 1]
            col[r, 4], col[r, 5] = sigma[a, k, 1, 0], sigma[a, k, 1, 1]
            col_n[r] = n_obs[a, k]
            col[r, 6] = exist[a, k]
        for r in range(rows):
            mu[r, k, 0], mu[r, k, 1] = col[r, 0], col[r, 1]
            sigma[r, k, 0, 0], sigma[r, k, 0, 1] = col[r, 2], col[r, 3]
            sigma[r, k, 1, 0], sigma[r, k, 1, 1] = col[r, 4], col[r, 5]
            n_obs[r, k] = col_n[r]
            exist[r, k] = col[r, 6]
    clean_check(mu, sigma, n_obs, dirty, written, dirty_list, n_dirty, resamples, exist,
                n_out)


@njit(cache=True, _nrt=False)
def copy_particle(src, dst, poses, count, mu, sigma, n_obs, exist, dirty_list, nd):
    """Row ``dst`` becomes a copy of row ``src``: its pose, landmark count and the dirty
    slots ``dirty_list[:nd]`` of its map (a clean slot holds the same bits in every row)."""
    poses[dst, 0], poses[dst, 1], poses[dst, 2] = poses[src, 0], poses[src, 1], poses[src, 2]
    count[dst] = count[src]
    for d in range(nd):
        k = dirty_list[d]
        mu[dst, k, 0], mu[dst, k, 1] = mu[src, k, 0], mu[src, k, 1]
        sigma[dst, k, 0, 0], sigma[dst, k, 0, 1] = sigma[src, k, 0, 0], sigma[src, k, 0, 1]
        sigma[dst, k, 1, 0], sigma[dst, k, 1, 1] = sigma[src, k, 1, 0], sigma[src, k, 1, 1]
        n_obs[dst, k] = n_obs[src, k]
        exist[dst, k] = exist[src, k]


@njit(cache=True, _nrt=False)
def resample_sorted(idx, n_out, poses, count, mu, sigma, n_obs, dirty, written, dirty_list,
                    n_dirty, resamples, exist):
    """:func:`resample_particles` for ancestors sorted in ascending order (those of
    :func:`low_variance_resample`), in place: no scratch copy, and a row that is its own
    ancestor is not copied at all. Rows whose ancestor lies above them are copied in
    ascending order, rows whose ancestor lies below them in descending order; with sorted
    ancestors no row is overwritten before the rows that copy it. Rows ``0..n_out-1`` hold
    the same bits as after :func:`resample_particles`; the rows past ``n_out`` (not
    particles now) are not copied: a row that becomes a particle again is a copy of its
    ancestor then, and :func:`clean_check` keeps their clean slots equal to every row's."""
    nd = n_dirty[0]
    for r in range(n_out):
        if idx[r] > r:
            copy_particle(idx[r], r, poses, count, mu, sigma, n_obs, exist, dirty_list, nd)
    for r in range(n_out - 1, -1, -1):
        if idx[r] < r:
            copy_particle(idx[r], r, poses, count, mu, sigma, n_obs, exist, dirty_list, nd)
    clean_check(mu, sigma, n_obs, dirty, written, dirty_list, n_dirty, resamples, exist,
                n_out)


@njit(cache=True, _nrt=False)
def clean_check(mu, sigma, n_obs, dirty, written, dirty_list, n_dirty, resamples, exist,
                n_rows):
    """The bookkeeping after a resampling to ``n_rows`` particles: every
    :data:`CLEAN_CHECK_EVERY` resamplings that copied dirty slots, those not written since
    the last check and now identical in rows ``0..n_rows-1`` are marked clean, and their
    values are copied into the rows past ``n_rows`` (which :func:`resample_sorted` does not
    copy), so a clean slot holds the same bits in every row."""
    nd = n_dirty[0]
    if not nd:
        return
    resamples[0] += 1
    if resamples[0] % CLEAN_CHECK_EVERY:
        return
    rows = mu.shape[0]
    keep = 0
    for d in range(nd):
        k = dirty_list[d]
        same = not written[k]
        r = 1
        while same and r < n_rows:
            same = (mu[r, k, 0] == mu[0, k, 0] and mu[r, k, 1] == mu[0, k, 1]
                    and sigma[r, k, 0, 0] == sigma[0, k, 0, 0]
                    and sigma[r, k, 0, 1] == sigma[0, k, 0, 1]
                    and sigma[r, k, 1, 0] == sigma[0, k, 1, 0]
                    and sigma[r, k, 1, 1] == sigma[0, k, 1, 1]
                    and n_obs[r, k] == n_obs[0, k]
                    and exist[r, k] == exist[0, k])
            r += 1
        if same:
            dirty[k] = False
            for r in range(n_rows, rows):
                mu[r, k, 0], mu[r, k, 1] = mu[0, k, 0], mu[0, k, 1]
                sigma[r, k, 0, 0], sigma[r, k, 0, 1] = sigma[0, k, 0, 0], sigma[0, k, 0, 1]
                sigma[r, k, 1, 0], sigma[r, k, 1, 1] = sigma[0, k, 1, 0], sigma[0, k, 1, 1]
                n_obs[r, k] = n_obs[0, k]
                exist[r, k] = exist[0, k]
        else:
            dirty_list[keep] = k
            keep += 1
    n_dirty[0] = keep
    for d in range(keep):  # only dirty slots are ever written
        written[dirty_list[d]] = False


# -- the spatial index of landmark slots (CESLAM / ACSLAM) ---------------------------------


#: The key of an empty row of a table (no cell key or landmark id is this small).
EMPTY_CELL = np.iinfo(np.int64).min


def new_grid(size: int = 64) -> np.ndarray:
    """An empty open-addressing hash table of ``size`` (a power of two) rows (key, value):
    the spatial index's cell table (cell key -> first entry of the cell's slot list,
    :func:`grid_add`) and the known-correspondence id table (landmark id -> slot)."""
    if size < 2 or size & (size - 1):
        raise ValueError(f"the table size must be a power of two >= 2, got {size}")
    table = np.empty((size, 2), dtype=np.int64)
    table[:, 0] = EMPTY_CELL
    table[:, 1] = -1
    return table


@njit(cache=True, inline="always")
def cell_key(x, y, cell):
    """The key of the grid cell holding (x, y)."""
    return np.int64(math.floor(x / cell)) * 4294967296 + np.int64(math.floor(y / cell))


@njit(cache=True)
def cell_row(head, key):
    """The row of the table ``head`` (:func:`new_grid`) that holds ``key``, or the empty row
    where it would go (linear probing from its Fibonacci hash)."""
    mask = head.shape[0] - 1
    h = key * -7046029254386353131
    i = (h ^ (h >> 29)) & mask
    while head[i, 0] != key and head[i, 0] != EMPTY_CELL:
        i = (i + 1) & mask
    return i


@njit(cache=True)
def table_put(head, key, value):
    """Store ``key -> value`` in the table ``head`` (which has an empty row left)."""
    row = cell_row(head, key)
    head[row, 0] = key
    head[row, 1] = value


@njit(cache=True)
def known_slots(id_table, ids, kept, n_z, first_free, slots, weigh_new, create):
    """Known correspondence: the slot of each kept observation ``ids[kept[j]]``, j < n_z.
    An id in ``id_table`` (landmark id -> slot) with a slot below ``first_free`` is in the
    map; any other id is new this step (``weigh_new[j]``: it is weighed with p0) and its
    first sighting (``create[j]``) takes the next free slot, a second sighting the same
    slot. Returns the number of new ids."""
    n_new = 0
    for j in range(n_z):
        lid = ids[kept[j]]
        row = cell_row(id_table, lid)
        create[j] = False
        if id_table[row, 0] == lid and id_table[row, 1] < first_free:
            slots[j] = id_table[row, 1]
            weigh_new[j] = False
            continue
        weigh_new[j] = True
        slots[j] = -1
        for i in range(j):
            if create[i] and ids[kept[i]] == lid:
                slots[j] = slots[i]
        if slots[j] < 0:
            slots[j] = first_free + n_new
            create[j] = True
            n_new += 1
    return n_new


@njit(cache=True)
def grid_rehash(old, new):
    """Every occupied row of the cell table ``old`` into the (larger, empty) ``new``."""
    for i in range(old.shape[0]):
        if old[i, 0] != EMPTY_CELL:
            j = cell_row(new, old[i, 0])
            new[j, 0] = old[i, 0]
            new[j, 1] = old[i, 1]


@njit(cache=True, inline="always", _nrt=False)
def grid_add(head, entry_slot, entry_next, n_entries, slot, x, y, cell):
    """Register that slot ``slot`` has a copy at (x, y): add it to that cell's list unless it
    is listed there already (``n_entries`` = [entries, occupied cells]). Entries are never
    removed (stale ones cost a few extra candidates); the candidates of a query are
    therefore a superset of the slots that can be in the gate."""
    key = cell_key(x, y, cell)
    row = cell_row(head, key)
    first = head[row, 1] if head[row, 0] == key else -1
    e = first
    while e >= 0:
        if entry_slot[e] == slot:
            return
        e = entry_next[e]
    if head[row, 0] != key:
        head[row, 0] = key
        n_entries[1] += 1
    i = n_entries[0]
    entry_slot[i] = slot
    entry_next[i] = first
    head[row, 1] = i
    n_entries[0] = i + 1


@njit(cache=True)
def sector_box(poses, n, radius, half_fov):
    """Axis-aligned box (x0, y0, x1, y1) holding the sensor sectors (``radius``, heading
    +- ``half_fov``) of particles ``0..n-1``: the sector of half-angle ``half_fov +
    spread`` around particle 0's heading (``spread`` the largest heading difference),
    placed anywhere in the box of the positions; its box is spanned by its apex, its edge
    points and the axis-extreme points inside its arc."""
    th0 = poses[0, 2]
    spread = 0.0
    x0 = x1 = poses[0, 0]
    y0 = y1 = poses[0, 1]
    for m in range(n):
        d = abs(poses[m, 2] - th0)  # headings in (-pi, pi]: |wrap(d)| = min(d, 2 pi - d)
        spread = max(spread, min(d, TWO_PI - d))
        x0 = min(x0, poses[m, 0])
        x1 = max(x1, poses[m, 0])
        y0 = min(y0, poses[m, 1])
        y1 = max(y1, poses[m, 1])
    half = min(half_fov + spread, math.pi)
    px0 = px1 = py0 = py1 = 0.0
    for a in (th0 - half, th0 + half):
        px0, px1 = min(px0, radius * math.cos(a)), max(px1, radius * math.cos(a))
        py0, py1 = min(py0, radius * math.sin(a)), max(py1, radius * math.sin(a))
    for axis in (0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi):
        if abs(wrap(axis - th0)) <= half:
            px0, px1 = min(px0, radius * math.cos(axis)), max(px1, radius * math.cos(axis))
            py0, py1 = min(py0, radius * math.sin(axis)), max(py1, radius * math.sin(axis))
    return x0 + px0, y0 + py0, x1 + px1, y1 + py1


@njit(cache=True, _nrt=False)
def grid_query_into(head, entry_slot, entry_next, cell, x0, y0, x1, y1, n_slots, seen, out):
    """The distinct slots (< ``n_slots``) registered in the cells overlapping the box, sorted,
    into ``out``; returns how many. ``seen`` (bool, >= ``n_slots``) is scratch."""
    i0, i1 = int(math.floor(x0 / cell)), int(math.floor(x1 / cell))
    j0, j1 = int(math.floor(y0 / cell)), int(math.floor(y1 / cell))
    for s in range(n_slots):
        seen[s] = False
    n = 0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            key = np.int64(i) * 4294967296 + np.int64(j)
            row = cell_row(head, key)
            e = head[row, 1] if head[row, 0] == key else -1
            while e >= 0:
                s = entry_slot[e]
                if s < n_slots and not seen[s]:
                    seen[s] = True
                    out[n] = s
                    n += 1
                e = entry_next[e]
    sort_slots(out, n)
    return n


@njit(cache=True, _nrt=False)
def sort_slots(a, n):
    """``a[:n]`` sorted in place (Shell sort, gaps 1, 4, 13, ...: no allocation)."""
    gap = 1
    while gap < n // 3:
        gap = 3 * gap + 1
    while gap >= 1:
        for i in range(gap, n):
            v = a[i]
            j = i
            while j >= gap and a[j - gap] > v:
                a[j] = a[j - gap]
                j -= gap
            a[j] = v
        gap //= 3


@njit(cache=True)
def grid_query(head, entry_slot, entry_next, cell, x0, y0, x1, y1, n_slots):
    """Sorted distinct slots (< ``n_slots``) registered in the cells overlapping the box."""
    out = np.empty(n_slots, np.int64)
    n = grid_query_into(head, entry_slot, entry_next, cell, x0, y0, x1, y1, n_slots,
                        np.empty(n_slots, np.bool_), out)
    return out[:n].copy()


# -- the step's input -----------------------------------------------------------------

INPUT_OK, BAD_ODOMETRY, BAD_RANGE, BAD_BEARING, NEGATIVE_RANGE = 0, 1, 2, 3, 4


@njit(cache=True, _nrt=False)
def select_observations(odometry, ranges, bearings, min_range, max_range, half_fov,
                        drop_edge, z, kept):
    """Check a step's input and keep the usable observations: ``z[i] = (range, bearing)``
    and ``kept[i]`` its index, for the observations at least ``min_range`` away (and,
    with ``drop_edge``, within ``max_range`` and ``half_fov``). Returns the number kept,
    or minus an error code (non-finite odometry / range / bearing, negative range)."""
    for i in range(3):
        if not math.isfinite(odometry[i]):
            return -BAD_ODOMETRY
    n = 0
    for j in range(ranges.shape[0]):
        r = ranges[j]
        b = bearings[j]
        if not math.isfinite(r):
            return -BAD_RANGE
        if not math.isfinite(b):
            return -BAD_BEARING
        if r < 0.0:
            return -NEGATIVE_RANGE
        if r < min_range or (drop_edge and (r > max_range or abs(b) > half_fov)):
            continue
        z[n, 0] = r
        z[n, 1] = b
        kept[n] = j
        n += 1
    return n


# -- one filter step -------------------------------------------------------------------


@njit(cache=True)
def step_scratch(n_slots, n_obs):
    """The scratch arrays of a step with up to ``n_slots`` landmark slots per particle and
    ``n_obs`` observations, for :func:`step_unknown` / :func:`step_known`: candidate slots,
    the spatial index query's marks, per candidate its slot and Eq. 4-7 terms, log Eq. 5 and
    d^2 per (observation, candidate), the association's owner / match / best, the pose
    Gaussian (s0, mean) and its Cholesky factor, the landmarks to remove. Made once per
    :func:`filter_log` call, and once per :class:`FilterState` (the filter's capacity) for
    :func:`filter_step`, not once per step."""
    return (np.empty(n_slots, np.int64), np.empty(n_slots, np.bool_),
            np.empty(n_slots, np.int64), np.empty((n_slots, 9)),
            np.empty((n_obs, n_slots)), np.empty((n_obs, n_slots)),
            np.empty(n_slots, np.int64), np.empty(n_obs, np.int64), np.empty(n_obs),
            np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(n_slots, np.int64),
            assignment_scratch(n_obs, n_slots))


@njit(cache=True, inline="always", _nrt=False)
def _pose_prior(poses, m, var, refines, pose_cov):
    if refines:
        motion_covariance_eq3(poses[m, 2], var, pose_cov[m])


@njit(cache=True, inline="always", _nrt=False)
def final_pose_eq8_9(poses, m, mean, cov, eps, samples_refined, chol):
    """Particle m's pose after Eq. 8-9: a draw from the refined Gaussian (FastSLAM 2.0 /
    CESLAM, standard normal ``eps[m]``) or its mean (ACSLAM)."""
    if samples_refined:
        sample_pose_eq8_9(mean, cov, eps[m], chol, poses[m])
    else:
        poses[m, 0], poses[m, 1], poses[m, 2] = mean[0], mean[1], mean[2]


@njit(cache=True, inline="always", _nrt=False)
def update_seen_landmark(mu, sigma, m, k, x, y, th, z_range, z_bearing, r00, r11):
    """Landmark k of particle m seen at (z_range, z_bearing) from the final pose (x, y, th):
    Eq. 4-7 there, then Eq. 11-13."""
    zr, zb, h00, h01, h10, h11, v00, v01, v11 = measurement_eq4_7(
        x, y, th, mu[m, k, 0], mu[m, k, 1], sigma[m, k, 0, 0], sigma[m, k, 0, 1],
        sigma[m, k, 1, 1], r00, r11)
    landmark_update_eq11_13(mu, sigma, m, k, z_range - zr, wrap(z_bearing - zb), h00, h01,
                            h10, h11, v00, v01, v11, r00, r11)


@njit(cache=True, _nrt=False)
def step_unknown(poses, log_w, count, mu, sigma, n_obs_lm, dirty, written,
                 dirty_list, n_dirty, exist, score, n, z, odometry, var, sd, eps_motion, eps_pose,
                 sample_motion, refines, samples_refined, assoc_pose_term, gated,
                 r00, r11, log_p0, gate_d2, new_d2, manage_existence, exist_hit, exist_miss,
                 exist_remove, exist_max, exist_decay, view_range, view_half_fov, gate_range,
                 gate_half_fov,
                 gate_range_margin, gate_bearing_margin, head, entry_slot, entry_next,
                 n_entries, cell, pose_cov, counters, out_log_w, out_w, u, population, m_min,
                 m_max, idx, resamples, work):
    """One step with unknown correspondence for particles ``0..n-1`` (``work`` from
    :func:`step_scratch`, for at least ``mu.shape[1]`` slots and ``z.shape[0]``
    observations).

    1. Eq. 3: FastSLAM 1.0 / ACSLAM (``sample_motion``) draw the pose; FastSLAM 2.0 /
       CESLAM keep the noise-free prediction as the mean of a Gaussian with the motion
       covariance (the refining filters' prior of Eq. 8-9).
    2. Candidates: every landmark of the particle; for CESLAM / ACSLAM (``gated``) the
       slots near the sensor footprint (spatial index), each put through :func:`in_gate`
       at the predicted pose (range and FOV widened to the step's largest measured range and
       bearing plus the margins) BEFORE any Eq. 4-7 arithmetic.
    3. Eq. 4-7 (with ``H_s Sigma_s H_s^T`` added when ``assoc_pose_term``), the Mahalanobis
       distance^2 and log Eq. 5 of every observation against each candidate;
       :func:`associate_eq5` (chi-square gate ``gate_d2``, one-to-one, new landmark beyond
       ``new_d2``, else rejected).
    4. Weight (Eq. 10 / 12): FastSLAM 1.0 and ACSLAM add log Eq. 5 of each match; FastSLAM
       2.0 / CESLAM the likelihood of each match including the motion noise, from Eq. 8-9.
       An unmatched observation (new landmark or rejected) adds ``log_p0``. The refining
       filters fuse the matches one after the
       other (Eq. 8-9, linearised at the predicted pose); FastSLAM 2.0 / CESLAM then draw
       the pose from the result (``eps_pose``), ACSLAM keeps its mean.
    5. Eq. 11-13 for each matched landmark and a new landmark per ``NEW_LANDMARK``
       observation, from the final pose; a rejected observation changes no landmark.
       With ``manage_existence``: a matched landmark's existence log odds rise by
       ``exist_hit`` (at most ``exist_max``), a new one starts at 0 (provisional), and
       :func:`existence_misses` lowers those in view that nothing explains;
       :func:`existence_sweep` lowers the provisional ones by ``exist_decay``; a landmark
       below ``exist_remove`` is removed (:func:`remove_landmark`, highest slot first).
    6. :func:`finish_step`: the weights, their ESS (Eq. 14-15) and, given the uniform
       draw ``u >= 0``, the next generation (Eq. 16 for ACSLAM, low-variance resampling).

    Returns (ESS, the number of particles now, the largest landmark count of a particle).
    """
    n_z = z.shape[0]
    predict_eq3(poses, n, odometry, sd, eps_motion if sample_motion else eps_motion[:0])
    # the gate, widened to the step's measurements
    g_range = gate_range
    g_fov = gate_half_fov
    for j in range(n_z):
        g_range = max(g_range, z[j, 0] + gate_range_margin)
        g_fov = max(g_fov, abs(z[j, 1]) + gate_bearing_margin)
    g_fov = min(g_fov, math.pi)
    g_cos2 = gate_cos2(g_fov)
    max_count = 0
    for m in range(n):
        max_count = max(max_count, count[m])
    # per-pair scratch: which slot, Eq. 4-7 terms, log Eq. 5 of each observation
    cand, seen, slot_of, terms, ll, d2, owner, match, best, s0, mean, chol, doomed, assign = work
    if gated and n_z and max_count:
        x0, y0, x1, y1 = sector_box(poses, n, g_range + 0.1, min(g_fov + 0.1, math.pi))
        n_cand_all = grid_query_into(head, entry_slot, entry_next, cell, x0, y0, x1, y1,
                                     max_count, seen, cand)
    else:
        n_cand_all = max_count
        for ci in range(max_count):
            cand[ci] = ci
    for m in range(n):
        counters[PARTICLE_STEPS] += 1
        _pose_prior(poses, m, var, refines, pose_cov)
        x, y, th = poses[m, 0], poses[m, 1], poses[m, 2]
        cos_th, sin_th = math.cos(th), math.sin(th)
        n_c = 0
        if n_z:
            for ci in range(n_cand_all):
                k = cand[ci]
                if k >= count[m]:
                    continue
                if gated:
                    counters[GATE_TESTS] += 1
                    if not in_sector(x, y, cos_th, sin_th, mu[m, k, 0], mu[m, k, 1],
                                     g_range, g_fov, g_cos2):
                        continue
                counters[PAIR_EVALS] += 1
                zr, zb, h00, h01, h10, h11, v00, v01, v11 = measurement_eq4_7(
                    x, y, th, mu[m, k, 0], mu[m, k, 1], sigma[m, k, 0, 0], sigma[m, k, 0, 1],
                    sigma[m, k, 1, 1], r00, r11)
                a, b, c = v00, v01, v11
                if assoc_pose_term:
                    e00, e01, e11 = pose_term_eq10(h00, h01, h10, h11, pose_cov[m])
                    a, b, c = a + e00, b + e01, c + e11
                slot_of[n_c] = k
                t = terms[n_c]
                t[0], t[1], t[2], t[3], t[4], t[5] = zr, zb, h00, h01, h10, h11
                t[6], t[7], t[8] = v00, v01, v11
                i00, i01, i11, log_norm = gaussian_eq5(a, b, c)
                for j in range(n_z):
                    dist2 = mahalanobis_eq5(z[j, 0] - zr, wrap(z[j, 1] - zb), i00, i01, i11)
                    d2[j, n_c] = dist2
                    ll[j, n_c] = log_norm - 0.5 * dist2  # log Eq. 5
                n_c += 1
        associate_eq5(ll, d2, n_z, n_c, log_p0, gate_d2, new_d2, owner, match, best, assign)
        # importance weight and proposal
        inc = 0.0
        last = -1  # ACSLAM's last match: Eq. 9 alone (see proposal_eq8_9)
        if refines:
            s0[0], s0[1], s0[2] = x, y, th
            mean[0], mean[1], mean[2] = x, y, th
            if not samples_refined:
                for j in range(n_z):
                    if match[j] >= 0:
                        last = j
        for j in range(n_z):
            ci = match[j]
            if ci < 0:
                inc += log_p0
                continue
            if not refines:
                inc += best[j]
                continue
            t = terms[ci]
            lik = proposal_eq8_9(mean, pose_cov[m], s0, t[2], t[3], t[4], t[5],
                                 z[j, 0] - t[0], wrap(z[j, 1] - t[1]), t[6], t[7], t[8],
                                 j != last)
            inc += lik if samples_refined else best[j]
        if refines:
            final_pose_eq8_9(poses, m, mean, pose_cov[m], eps_pose, samples_refined, chol)
        log_w[m] += inc
        score[m] += inc
        # landmark updates (Eq. 11-13) and new landmarks, from the final pose
        x, y, th = poses[m, 0], poses[m, 1], poses[m, 2]
        for j in range(n_z):
            ci = match[j]
            if ci >= 0:
                k = slot_of[ci]
                old = cell_key(mu[m, k, 0], mu[m, k, 1], cell)
                update_seen_landmark(mu, sigma, m, k, x, y, th, z[j, 0], z[j, 1], r00, r11)
                counters[LANDMARK_UPDATES] += 1
                n_obs_lm[m, k] += 1
                if manage_existence:
                    existence_hit(exist, m, k, exist_hit, exist_max)
                if gated and cell_key(mu[m, k, 0], mu[m, k, 1], cell) != old:
                    grid_add(head, entry_slot, entry_next, n_entries, k, mu[m, k, 0],
                             mu[m, k, 1], cell)
                mark_dirty(dirty, written, dirty_list, n_dirty, k)
            elif ci == NEW_LANDMARK:
                k = count[m]
                count[m] = k + 1
                init_landmark(mu, sigma, m, k, x, y, th, z[j, 0], z[j, 1], r00, r11)
                n_obs_lm[m, k] = 1
                exist[m, k] = 0.0  # provisional
                if gated:
                    grid_add(head, entry_slot, entry_next, n_entries, k, mu[m, k, 0],
                             mu[m, k, 1], cell)
                mark_dirty(dirty, written, dirty_list, n_dirty, k)
        # existence: misses of the landmarks in view that nothing explains, removals
        if manage_existence and n_z:
            existence_misses(mu, exist, m, x, y, th, slot_of, n_c, d2, match, n_z, new_d2,
                             exist_miss, view_range, view_half_fov)
            n_doomed = existence_sweep(exist, count, m, exist_decay, exist_remove, slot_of,
                                       n_c, doomed, dirty, written, dirty_list, n_dirty)
            for d in range(n_doomed - 1, -1, -1):
                k = doomed[d]
                remove_landmark(mu, sigma, n_obs_lm, exist, count, m, k)
                if k < count[m]:
                    mark_dirty(dirty, written, dirty_list, n_dirty, k)
                    if gated:
                        grid_add(head, entry_slot, entry_next, n_entries, k, mu[m, k, 0],
                                 mu[m, k, 1], cell)
    return finish_step(poses, log_w, count, mu, sigma, n_obs_lm, dirty, written, dirty_list,
                       n_dirty, exist, score, n, out_log_w, out_w, u, population, m_min, m_max,
                       idx, resamples)


@njit(cache=True, _nrt=False)
def step_known(poses, log_w, count, mu, sigma, n_obs_lm, dirty, written,
               dirty_list, n_dirty, exist, score, n, z, slots, weigh_new, create, odometry, var, sd,
               eps_motion, eps_pose, sample_motion, refines, samples_refined, r00, r11,
               log_p0, gate_d2, pose_cov, counters, out_log_w, out_w, u, population, m_min,
               m_max, idx, resamples, work):
    """One step with known correspondence for particles ``0..n-1``: the id selects slot
    ``slots[j]`` in every particle, so there is no association and no gate.

    The observations are taken one at a time, each weighed by log Eq. 5 at the current pose
    (with ``V + H_s Sigma_s H_s^T`` for the refining filters, ACSLAM included) and, for the
    refining filters, refining the pose by Eq. 8-9 (linearised at the current mean, whose
    refined covariance is the prior of the next observation). A landmark not in the map yet
    (``weigh_new[j]``) adds ``log_p0``. The chi-square gate rejects outliers here too: an
    observation of a mapped id whose innovation has a Mahalanobis distance^2 above
    ``gate_d2`` (under the covariance that weighs it) adds ``log_p0`` instead, refines no
    pose and updates no landmark (``gate_d2 = inf``: no gate). Then, from the final pose
    and in order, Eq. 11-13 for every other known landmark and a new landmark where
    ``create[j]`` (the first sighting of an id; a second sighting in the same step updates
    it). Then :func:`finish_step`, as in :func:`step_unknown`, whose return value it shares.
    """
    n_z = z.shape[0]
    predict_eq3(poses, n, odometry, sd, eps_motion if sample_motion else eps_motion[:0])
    s0, mean, chol = work[9], work[10], work[11]
    rejected = work[7]  # 1: the observation is beyond the gate (the match scratch, unused)
    gating = gate_d2 < math.inf
    for m in range(n):
        counters[PARTICLE_STEPS] += 1
        _pose_prior(poses, m, var, refines, pose_cov)
        mean[0], mean[1], mean[2] = poses[m, 0], poses[m, 1], poses[m, 2]
        inc = 0.0
        for j in range(n_z):
            rejected[j] = 0
            if weigh_new[j]:
                inc += log_p0
                continue
            k = slots[j]
            counters[PAIR_EVALS] += 1
            zr, zb, h00, h01, h10, h11, v00, v01, v11 = measurement_eq4_7(
                mean[0], mean[1], mean[2], mu[m, k, 0], mu[m, k, 1], sigma[m, k, 0, 0],
                sigma[m, k, 0, 1], sigma[m, k, 1, 1], r00, r11)
            n0, n1 = z[j, 0] - zr, wrap(z[j, 1] - zb)
            if gating:
                a, b, c = v00, v01, v11
                if refines:
                    e00, e01, e11 = pose_term_eq10(h00, h01, h10, h11, pose_cov[m])
                    a, b, c = a + e00, b + e01, c + e11
                i00, i01, i11, _ = gaussian_eq5(a, b, c)
                if mahalanobis_eq5(n0, n1, i00, i01, i11) > gate_d2:
                    rejected[j] = 1
                    inc += log_p0
                    continue
            if refines:
                s0[0], s0[1], s0[2] = mean[0], mean[1], mean[2]
                inc += proposal_eq8_9(mean, pose_cov[m], s0, h00, h01, h10, h11, n0, n1,
                                      v00, v01, v11)
            else:
                inc += log_likelihood_eq5(n0, n1, v00, v01, v11)
        if refines:
            final_pose_eq8_9(poses, m, mean, pose_cov[m], eps_pose, samples_refined, chol)
        log_w[m] += inc
        score[m] += inc
        x, y, th = poses[m, 0], poses[m, 1], poses[m, 2]
        for j in range(n_z):
            if rejected[j]:
                continue
            k = slots[j]
            if create[j]:
                init_landmark(mu, sigma, m, k, x, y, th, z[j, 0], z[j, 1], r00, r11)
                n_obs_lm[m, k] = 1
                exist[m, k] = 0.0
                count[m] = max(count[m], k + 1)
            else:
                update_seen_landmark(mu, sigma, m, k, x, y, th, z[j, 0], z[j, 1], r00, r11)
                counters[LANDMARK_UPDATES] += 1
                n_obs_lm[m, k] += 1
            mark_dirty(dirty, written, dirty_list, n_dirty, k)
    return finish_step(poses, log_w, count, mu, sigma, n_obs_lm, dirty, written, dirty_list,
                       n_dirty, exist, score, n, out_log_w, out_w, u, population, m_min, m_max,
                       idx, resamples)


# -- one step called from Python ---------------------------------------------------------
#
# A compiled call costs about 50 ns per array argument (numba wraps each array on the way
# in), and a Generator argument about 10 us, so a step's arrays, constants and random
# generator travel as one struct, :class:`FilterState`, built when one of them is
# (re)allocated and passed as a single argument.

@structref.register
class FilterStateType(nb.StructRef):
    """The numba type of :class:`FilterState`."""

    def preprocess_fields(self, fields):
        return tuple((name, nb.unliteral(t)) for name, t in fields)


class FilterState(structref.StructRefProxy):
    """A filter's arrays, constants and random generator as one argument of
    :func:`filter_step` (made by :func:`filter_state`; it holds the arrays and the
    generator themselves, not copies, so it is made again whenever an array is reallocated
    or the generator replaced)."""


structref.define_boxing(FilterStateType, FilterState)

_F1, _F2, _F3, _F4 = nb.float64[::1], nb.float64[:, ::1], nb.float64[:, :, ::1], \
    nb.float64[:, :, :, ::1]
_I1, _I2, _B1 = nb.int64[::1], nb.int64[:, ::1], nb.bool_[::1]
_F, _I, _B = nb.float64, nb.int64, nb.boolean
_RNG = nb.NumPyRandomGeneratorType("NumPyRandomGeneratorType")
#: The type of :func:`step_scratch`'s tuple (with :func:`assignment_scratch`'s inside).
_WORK = nb.types.Tuple((_I1, _B1, _I1, _F2, _F2, _F2, _I1, _I1, _F1, _F1, _F1, _F2, _I1,
                        nb.types.Tuple((_I1, _F2, _I1, _F1, _F1, _I1, _I1, _F1, _B1))))
#: The fields of :class:`FilterState`, in :func:`filter_state`'s argument order: the
#: particle set's arrays (:meth:`.particles.ParticleSet.state`), its id table, the
#: selection score, the step's observation buffers, the motion noise, the draw buffers, the
#: spatial index, the step's scratch; the generator; the filter's constants (the
#: :func:`select_observations`, :func:`motion_variances_eq3`, :func:`step_unknown` /
#: :func:`step_known` and :func:`finish_step` arguments of the same names). Last, not an
#: argument of :func:`filter_state`: the step's scratch (:func:`step_scratch` for the slots
#: of ``mu`` and the observations of ``z``), which :func:`filter_state` makes.
FILTER_STATE_TYPE = FilterStateType((
    ("poses", _F2), ("log_w", _F1), ("count", _I1), ("mu", _F3), ("sigma", _F4),
    ("n_obs_lm", _I2), ("dirty", _B1), ("written", _B1), ("dirty_list", _I1), ("n_dirty",
    _I1), ("exist", _F2), ("id_table", _I2), ("score", _F1), ("z", _F2), ("kept", _I1),
    ("slots", _I1), ("weigh_new", _B1), ("create", _B1), ("var", _F1), ("sd", _F1),
    ("motion_base", _F1), ("motion_per_m", _F1), ("motion_per_rad", _F1), ("eps_motion",
    _F2), ("eps_pose", _F2), ("head", _I2), ("entry_slot", _I1), ("entry_next", _I1),
    ("n_entries", _I1), ("pose_cov", _F3), ("counters", _I1), ("out_log_w", _F1), ("out_w",
    _F1), ("idx", _I1), ("resamples", _I1), ("rng", _RNG), ("known", _B), ("min_range",
    _F), ("max_range", _F), ("half_fov", _F), ("drop_edge", _B), ("scaled_motion", _B),
    ("draw_motion", _B), ("sample_motion", _B), ("refines", _B), ("samples_refined", _B),
    ("assoc_pose_term", _B), ("gated", _B), ("r00", _F), ("r11", _F), ("log_p0", _F),
    ("gate_d2", _F), ("known_gate_d2", _F), ("new_d2", _F), ("manage_existence", _B),
    ("exist_hit", _F), ("exist_miss", _F), ("exist_remove", _F), ("exist_max", _F),
    ("exist_decay", _F), ("view_range", _F), ("view_half_fov", _F), ("gate_range", _F),
    ("gate_half_fov", _F), ("gate_range_margin", _F), ("gate_bearing_margin", _F), ("cell",
    _F), ("always_resamples", _B), ("population", _B), ("m_min", _I), ("m_max", _I),
    ("work", _WORK)
))


@njit(cache=True)
def _new_filter_state(poses, log_w, count, mu, sigma, n_obs_lm, dirty, written, dirty_list,
                      n_dirty, exist, id_table, score, z, kept, slots, weigh_new, create,
                      var, sd, motion_base, motion_per_m, motion_per_rad, eps_motion,
                      eps_pose, head, entry_slot, entry_next, n_entries, pose_cov, counters,
                      out_log_w, out_w, idx, resamples, rng, known, min_range, max_range,
                      half_fov, drop_edge, scaled_motion, draw_motion, sample_motion,
                      refines, samples_refined, assoc_pose_term, gated, r00, r11, log_p0,
                      gate_d2, known_gate_d2, new_d2, manage_existence, exist_hit,
                      exist_miss, exist_remove, exist_max, exist_decay, view_range,
                      view_half_fov, gate_range, gate_half_fov, gate_range_margin,
                      gate_bearing_margin, cell, always_resamples, population, m_min,
                      m_max):
    s = structref.new(FILTER_STATE_TYPE)
    s.poses = poses
    s.log_w = log_w
    s.count = count
    s.mu = mu
    s.sigma = sigma
    s.n_obs_lm = n_obs_lm
    s.dirty = dirty
    s.written = written
    s.dirty_list = dirty_list
    s.n_dirty = n_dirty
    s.exist = exist
    s.id_table = id_table
    s.score = score
    s.z = z
    s.kept = kept
    s.slots = slots
    s.weigh_new = weigh_new
    s.create = create
    s.var = var
    s.sd = sd
    s.motion_base = motion_base
    s.motion_per_m = motion_per_m
    s.motion_per_rad = motion_per_rad
    s.eps_motion = eps_motion
    s.eps_pose = eps_pose
    s.head = head
    s.entry_slot = entry_slot
    s.entry_next = entry_next
    s.n_entries = n_entries
    s.pose_cov = pose_cov
    s.counters = counters
    s.out_log_w = out_log_w
    s.out_w = out_w
    s.idx = idx
    s.resamples = resamples
    s.rng = rng
    s.known = known
    s.min_range = min_range
    s.max_range = max_range
    s.half_fov = half_fov
    s.drop_edge = drop_edge
    s.scaled_motion = scaled_motion
    s.draw_motion = draw_motion
    s.sample_motion = sample_motion
    s.refines = refines
    s.samples_refined = samples_refined
    s.assoc_pose_term = assoc_pose_term
    s.gated = gated
    s.r00 = r00
    s.r11 = r11
    s.log_p0 = log_p0
    s.gate_d2 = gate_d2
    s.known_gate_d2 = known_gate_d2
    s.new_d2 = new_d2
    s.manage_existence = manage_existence
    s.exist_hit = exist_hit
    s.exist_miss = exist_miss
    s.exist_remove = exist_remove
    s.exist_max = exist_max
    s.exist_decay = exist_decay
    s.view_range = view_range
    s.view_half_fov = view_half_fov
    s.gate_range = gate_range
    s.gate_half_fov = gate_half_fov
    s.gate_range_margin = gate_range_margin
    s.gate_bearing_margin = gate_bearing_margin
    s.cell = cell
    s.always_resamples = always_resamples
    s.population = population
    s.m_min = m_min
    s.m_max = m_max
    s.work = step_scratch(mu.shape[1], z.shape[0])
    return s


def filter_state(*values) -> FilterState:
    """The :class:`FilterState` of ``values`` (in the order of :data:`FILTER_STATE_TYPE`,
    all fields but the last; the arrays C-contiguous, of the field types), with the step's
    scratch :func:`step_scratch` made for their capacity (once, not once per step). With
    ``NUMBA_DISABLE_JIT`` a plain namespace of the same fields, which the kernels run as
    Python read the same way."""
    if numba_config.DISABLE_JIT:
        fields = dict(zip(list(FILTER_STATE_TYPE.field_dict)[:-1], values, strict=True))
        fields["work"] = step_scratch(fields["mu"].shape[1], fields["z"].shape[0])
        return SimpleNamespace(**fields)
    return _new_filter_state(*values)


STEP_DONE, STEP_NEEDS_ROOM = 0, 1


@njit(cache=True)
def filter_step(s, n, odometry, ranges, bearings, ids):
    """One step of :meth:`.filters.SLAMFilter.step` for particles ``0..n-1`` on the filter's
    state ``s`` (:class:`FilterState`), as one call:

    1. :func:`select_observations` (into ``s.z`` / ``s.kept``); known correspondence: the
       slots of the ``ids`` (:func:`known_slots`).
    2. Room: nothing is changed when the step needs more than is allocated (landmark
       slots: the largest count plus the observations, or the first free slot plus the new
       ids; spatial-index entries and cells: ``2 n n_z`` more); the caller grows the
       arrays and calls again.
    3. The step's motion noise (:func:`motion_variances_eq3`, with ``scaled_motion``) and
       the draws from ``s.rng``, in this order: the Eq. 3 noise (n, 3) (``draw_motion``),
       the Eq. 8-9 draw (n, 3) (``samples_refined``), and on a step with observations of a
       filter that resamples every such step one uniform.
    4. :func:`step_known` or :func:`step_unknown`.

    The step's scratch is ``s.work`` (made with the state, once per capacity): as a
    tuple argument its ~20 arrays would be typed by numba's dispatcher, through Python, on
    every call.

    Returns ``(code, n_z, ESS, the number of particles now, the number of new ids)`` with
    ``code`` :data:`STEP_DONE`, :data:`STEP_NEEDS_ROOM` or minus a
    :func:`select_observations` error code (nothing drawn or changed then).
    """
    z, kept = s.z, s.kept
    n_z = select_observations(odometry, ranges, bearings, s.min_range, s.max_range,
                              s.half_fov, s.drop_edge, z, kept)
    if n_z < 0:
        return n_z, 0, 0.0, n, 0
    mu, count = s.mu, s.count
    n_new = 0
    if s.known:
        first_free = count[0] if n_z else 0
        n_new = known_slots(s.id_table, ids, kept, n_z, first_free, s.slots, s.weigh_new,
                            s.create)
        if first_free + n_new > mu.shape[1]:
            return STEP_NEEDS_ROOM, n_z, 0.0, n, n_new
    elif n_z and (largest_count(count, n) + n_z > mu.shape[1] or (
            s.gated and (s.n_entries[0] + 2 * n * n_z > s.entry_slot.shape[0]
                         or 2 * (s.n_entries[1] + 2 * n * n_z) > s.head.shape[0]))):
        return STEP_NEEDS_ROOM, n_z, 0.0, n, 0
    if s.scaled_motion:
        motion_variances_eq3(odometry, s.motion_base, s.motion_per_m, s.motion_per_rad,
                             s.var, s.sd)
    rng = s.rng
    if s.draw_motion:
        draw_standard_normal(rng, s.eps_motion, n)
    if s.samples_refined:
        draw_standard_normal(rng, s.eps_pose, n)
    u = rng.random() if n_z and s.always_resamples else -1.0
    e_motion = s.eps_motion[:n] if s.draw_motion else s.eps_motion[:0]
    e_pose = s.eps_pose[:n] if s.samples_refined else s.eps_pose[:0]
    if s.known:
        ess, n_next, _ = step_known(
            s.poses, s.log_w, count, mu, s.sigma, s.n_obs_lm, s.dirty, s.written,
            s.dirty_list, s.n_dirty, s.exist, s.score, n, z[:n_z], s.slots[:n_z],
            s.weigh_new[:n_z], s.create[:n_z], odometry, s.var, s.sd, e_motion, e_pose,
            s.sample_motion, s.refines, s.samples_refined, s.r00, s.r11, s.log_p0,
            s.known_gate_d2, s.pose_cov, s.counters, s.out_log_w, s.out_w, u, s.population,
            s.m_min, s.m_max, s.idx, s.resamples, s.work)
    else:
        ess, n_next, _ = step_unknown(
            s.poses, s.log_w, count, mu, s.sigma, s.n_obs_lm, s.dirty, s.written,
            s.dirty_list, s.n_dirty, s.exist, s.score, n, z[:n_z], odometry, s.var, s.sd,
            e_motion, e_pose, s.sample_motion, s.refines, s.samples_refined,
            s.assoc_pose_term, s.gated, s.r00, s.r11, s.log_p0, s.gate_d2, s.new_d2,
            s.manage_existence, s.exist_hit, s.exist_miss, s.exist_remove, s.exist_max,
            s.exist_decay, s.view_range, s.view_half_fov, s.gate_range, s.gate_half_fov,
            s.gate_range_margin, s.gate_bearing_margin, s.head, s.entry_slot, s.entry_next,
            s.n_entries, s.cell, s.pose_cov, s.counters, s.out_log_w, s.out_w, u,
            s.population, s.m_min, s.m_max, s.idx, s.resamples, s.work)
    return STEP_DONE, n_z, ess, n_next, n_new


_STEP_ENTRY: list = []


def filter_step_for_c_arrays():
    """:func:`filter_step` for its usual argument types (a :class:`FilterState`, an int,
    C-contiguous, aligned, writable float64 odometry / ranges / bearings and int64 ids) as
    the compiled entry point itself (numba's ``Dispatcher.compile`` of that signature,
    loaded from numba's cache when it is there). Calling it skips the dispatcher's typing
    of every argument on every call, which costs most on a step that starts on cold
    caches (docs/results.md, Speed). The caller must check the argument types (the entry
    point reads an array by the layout of the signature). With ``NUMBA_DISABLE_JIT`` it
    is :func:`filter_step`."""
    if not _STEP_ENTRY:
        if numba_config.DISABLE_JIT:
            _STEP_ENTRY.append(filter_step)
        else:
            _STEP_ENTRY.append(filter_step.compile(
                (FILTER_STATE_TYPE, nb.int64, _F1, _F1, _F1, _I1)))
    return _STEP_ENTRY[0]


# -- a whole recorded log in one call ------------------------------------------------------

LOG_DONE, LOG_NEEDS_ROOM = 0, 1


@njit(cache=True, _nrt=False)
def draw_standard_normal(rng, out, n):
    """Rows ``0..n-1`` of ``out`` (., 3) filled from ``rng`` in C order: the same numbers as
    ``rng.standard_normal((n, 3))``."""
    for m in range(n):
        for i in range(3):
            out[m, i] = rng.standard_normal()


@njit(cache=True, _nrt=False)
def best_particle(score, n):
    """The particle of ``0..n-1`` with the largest score (the first on ties)."""
    top = 0
    for m in range(1, n):
        if score[m] > score[top]:
            top = m
    return top


@njit(cache=True, _nrt=False)
def best_and_mean_pose(poses, score, w, n, best, mean):
    """The estimates recorded per step: ``best`` the pose of the particle with the largest
    score (:func:`best_particle`), ``mean`` the ``w``-weighted mean pose with the circular
    mean of the headings."""
    top = best_particle(score, n)
    best[0], best[1], best[2] = poses[top, 0], poses[top, 1], poses[top, 2]
    sx = sy = ss = sc = 0.0
    for m in range(n):
        sx += w[m] * poses[m, 0]
        sy += w[m] * poses[m, 1]
        ss += w[m] * math.sin(poses[m, 2])
        sc += w[m] * math.cos(poses[m, 2])
    mean[0], mean[1] = sx, sy
    mean[2] = 0.0 if ss == 0.0 and sc == 0.0 else wrap(math.atan2(ss, sc))


@njit(cache=True, _nrt=False)
def filter_log(rng, t_start, t_end, odometry, offsets, obs_range, obs_bearing, obs_slot,
               obs_weigh_new, obs_create, known, poses, log_w, count, mu, sigma, n_obs_lm,
               dirty, written, dirty_list, n_dirty, exist, score, n, z, kept, slots,
               weigh_new, create, min_range, max_range, half_fov, drop_edge, var, sd,
               scaled_motion, var_base, var_per_m, var_per_rad,
               eps_motion, eps_pose, draw_motion, sample_motion, refines, samples_refined,
               assoc_pose_term, gated, r00, r11, log_p0, gate_d2, known_gate_d2, new_d2,
               manage_existence,
               exist_hit, exist_miss, exist_remove, exist_max, exist_decay, view_range,
               view_half_fov,
               gate_range, gate_half_fov,
               gate_range_margin, gate_bearing_margin, head, entry_slot, entry_next,
               n_entries, cell, pose_cov, counters, out_log_w, out_w, population, m_min,
               m_max, idx, resamples, always_resamples, resample_ess_ratio, out_best,
               out_mean, out_n, out_ess, work):
    """Steps ``t_start..t_end-1`` of a recorded log in one call, on the step's scratch
    ``work`` (:func:`step_scratch` for the arrays' capacity): for each step exactly what
    :meth:`.filters.SLAMFilter.step` does (:func:`select_observations`, the draws from
    ``rng`` in the same order, :func:`step_known` / :func:`step_unknown`, the ESS-triggered
    resampling of the fixed filters), then the step's estimates into ``out_best[t + 1]``,
    ``out_mean[t + 1]`` (:func:`best_and_mean_pose`), ``out_n[t]``, ``out_ess[t]``. With
    ``scaled_motion`` the motion noise ``var`` / ``sd`` of each step is
    :func:`motion_variances_eq3` of its odometry.

    The log is flat (``offsets[t]..offsets[t + 1]`` index the observations of step t);
    with known correspondence ``obs_slot`` / ``obs_weigh_new`` / ``obs_create`` give, per
    observation, the slot its id selects and whether it is new to the map / its first
    sighting (-1 for an observation that is dropped).

    Returns ``(t, code, n, ess)``: the step reached, the population and last ESS, with
    ``code`` :data:`LOG_DONE`, :data:`LOG_NEEDS_ROOM` (step t needs more landmark slots or
    index entries than are allocated: the caller grows them and calls again from step t,
    or runs step t itself and calls again from t + 1) or minus a
    :func:`select_observations` error code.

    It allocates nothing, so it is compiled without reference counting: with it, each
    step's call of :func:`step_unknown` / :func:`step_known` incremented and decremented
    the count of every array argument and view (about 40 atomic pairs a step).
    """
    ess = 0.0
    for t in range(t_start, t_end):
        a = offsets[t]
        n_z = select_observations(odometry[t], obs_range[a:offsets[t + 1]],
                                  obs_bearing[a:offsets[t + 1]], min_range, max_range,
                                  half_fov, drop_edge, z, kept)
        if n_z < 0:
            return t, n_z, n, ess
        if scaled_motion:
            motion_variances_eq3(odometry[t], var_base, var_per_m, var_per_rad, var, sd)
        if known:
            for j in range(n_z):
                slots[j] = obs_slot[a + kept[j]]
                weigh_new[j] = obs_weigh_new[a + kept[j]]
                create[j] = obs_create[a + kept[j]]
                if slots[j] >= mu.shape[1]:
                    return t, LOG_NEEDS_ROOM, n, ess
        elif n_z and (largest_count(count, n) + n_z > mu.shape[1] or (
                gated and (n_entries[0] + 2 * n * n_z > entry_slot.shape[0]
                           or 2 * (n_entries[1] + 2 * n * n_z) > head.shape[0]))):
            return t, LOG_NEEDS_ROOM, n, ess
        if draw_motion:
            draw_standard_normal(rng, eps_motion, n)
        if samples_refined:
            draw_standard_normal(rng, eps_pose, n)
        u = rng.random() if n_z and always_resamples else -1.0
        e_motion = eps_motion[:n] if draw_motion else eps_motion[:0]
        e_pose = eps_pose[:n] if samples_refined else eps_pose[:0]
        if known:
            ess, n_next, _ = step_known(
                poses, log_w, count, mu, sigma, n_obs_lm, dirty, written, dirty_list,
                n_dirty, exist, score, n, z[:n_z], slots[:n_z], weigh_new[:n_z], create[:n_z],
                odometry[t], var, sd, e_motion, e_pose, sample_motion, refines,
                samples_refined, r00, r11, log_p0, known_gate_d2, pose_cov, counters,
                out_log_w, out_w, u, population, m_min, m_max, idx, resamples, work)
        else:
            ess, n_next, _ = step_unknown(
                poses, log_w, count, mu, sigma, n_obs_lm, dirty, written, dirty_list,
                n_dirty, exist, score, n, z[:n_z], odometry[t], var, sd, e_motion, e_pose,
                sample_motion, refines, samples_refined, assoc_pose_term, gated, r00, r11,
                log_p0, gate_d2, new_d2, manage_existence, exist_hit, exist_miss,
                exist_remove, exist_max, exist_decay, view_range, view_half_fov, gate_range,
                gate_half_fov, gate_range_margin, gate_bearing_margin,
                head, entry_slot, entry_next, n_entries, cell, pose_cov, counters,
                out_log_w, out_w, u, population, m_min, m_max, idx, resamples, work)
        n = n_next
        if n_z and not always_resamples:
            resample_if_degenerate(rng, ess, resample_ess_ratio, poses, log_w, count, mu,
                                   sigma, n_obs_lm, dirty, written, dirty_list, n_dirty,
                                   exist, score, n, out_log_w, out_w, idx, resamples)
        normalise_weights(log_w, n, out_log_w, out_w)
        best_and_mean_pose(poses, score, out_w, n, out_best[t + 1], out_mean[t + 1])
        out_n[t] = n
        out_ess[t] = ess
    return t_end, LOG_DONE, n, ess


@njit(cache=True, _nrt=False)
def resample_if_degenerate(rng, ess, ratio, poses, log_w, count, mu, sigma, n_obs_lm, dirty,
                           written, dirty_list, n_dirty, exist, score, n, out_log_w, out_w,
                           idx, resamples):
    """The fixed filters with ``resample_ess_ratio < 1``, after a step with observations:
    low-variance resampling (one uniform from ``rng``) when ``ESS < ratio * M``, else the
    normalised log weights are kept (``out_log_w`` / ``out_w`` hold the step's)."""
    if ess >= ratio * n:
        for m in range(n):
            log_w[m] = out_log_w[m]
        return
    next_generation(out_w, n, n, rng.random(), idx, poses, count, mu, sigma, n_obs_lm, dirty,
                    written, dirty_list, n_dirty, resamples, exist)
    for m in range(n):
        score[m] = out_log_w[idx[m]]
    log_w[:] = -math.log(n)


def check_compiled() -> None:
    """Compile (or load from numba's cache) a small kernel, so a platform where numba cannot
    compile fails at import with a clear message rather than at the first step."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        logger.warning("NUMBA_DISABLE_JIT is set: the SLAM kernels run as plain Python "
                       "(correct, but about 100x slower)")
        return
    try:
        wrap(0.0)
    except Exception as exc:  # noqa: BLE001 - any compiler failure is reported the same way
        raise ImportError(
            "acslam_gym.slam could not compile its numba kernels on this platform "
            f"({type(exc).__name__}: {exc}); numba >= 0.68 with a matching llvmlite is "
            "required, there is no pure-Python fallback"
        ) from exc



@njit(cache=True, _nrt=False)
def next_generation(w, n, n_out, u, idx, poses, count, mu, sigma, n_obs, dirty, written,
                    dirty_list, n_dirty, resamples, exist):
    """Low-variance resampling of particles ``0..n-1`` (weights ``w``, draw ``u``) to
    ``n_out`` particles (``idx`` receives the ancestors, sorted), then the copies
    (:func:`resample_sorted`)."""
    low_variance_resample(w, n, n_out, u, idx)
    resample_sorted(idx, n_out, poses, count, mu, sigma, n_obs, dirty, written, dirty_list,
                    n_dirty, resamples, exist)


@njit(cache=True, _nrt=False)
def finish_step(poses, log_w, count, mu, sigma, n_obs_lm, dirty, written, dirty_list,
                n_dirty, exist, score, n, out_log_w, out_w, u, population, m_min, m_max, idx,
                resamples):
    """The end of a step: normalised weights and their ESS (Eq. 14-15); then, given a
    uniform draw ``u >= 0``, the next generation: P particles by Eq. 16 (``population``,
    ACSLAM) or n, drawn by low-variance resampling (ancestors in ``idx``), whose scores
    are their ancestors' normalised log weights and whose weights are uniform.

    Returns (ESS, the number of particles now, the largest landmark count).
    """
    ess = weigh(log_w, n, out_log_w, out_w)
    n_next = n
    if u >= 0.0:
        n_next = population_eq16(ess, n, m_min, m_max) if population else n
        next_generation(out_w, n, n_next, u, idx, poses, count, mu, sigma, n_obs_lm, dirty,
                        written, dirty_list, n_dirty, resamples, exist)
        for r in range(n_next):
            score[r] = out_log_w[idx[r]]
        log_w[:] = -math.log(n_next)
    return ess, n_next, largest_count(count, n_next)


check_compiled()
