"""The step functions of the FastSLAM family, one per equation of the paper.

Every function is vectorised: poses broadcast against landmarks, so a call evaluates all
particles (and, where it applies, all landmarks) at once. Shapes use ``...`` for any
leading batch shape; a pose is (x, y, theta), a landmark a 2-D point, a measurement
(range, bearing). Matrices are the trailing two axes.

Conventions (docs/developer/conventions.md): odometry increments (dx, dy, dtheta) are in the robot
frame at the previous pose; bearings are counter-clockwise from the heading; angles are
wrapped to (-pi, pi] with :func:`acslam_gym.angles.wrap_angle`.

2x2 and 3x3 algebra on (M, K) grids is written out per component: for the small matrices
of this filter that is far cheaper than batched ``matmul``/``inv`` calls.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acslam_gym.angles import wrap_angle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Predicted ranges are clamped to this (m) before dividing by them, so a particle sitting
#: exactly on a landmark gives large but finite Jacobians instead of NaN.
MIN_RANGE = 1e-6
#: Floor on 2x2 determinants (V is at least R, so this only guards round-off).
_MIN_DET = 1e-300
LOG_2PI = math.log(2.0 * math.pi)
TWO_PI = 2.0 * math.pi


# -- small linear algebra helpers ---------------------------------------------------------


def _t(m: FloatArray) -> FloatArray:
    """Transpose of the trailing two axes."""
    return np.swapaxes(m, -1, -2)


def _symmetrise(m: FloatArray) -> FloatArray:
    return 0.5 * (m + _t(m))


_ADJ_SIGN = np.array([[1.0, -1.0], [-1.0, 1.0]])


def inv2(m: FloatArray) -> FloatArray:
    """Closed-form inverse of (..., 2, 2) matrices with a positive determinant (covariances);
    the determinant is floored at a tiny positive value."""
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    inv_det = 1.0 / np.maximum(det, _MIN_DET)
    return m[..., ::-1, ::-1] * _ADJ_SIGN * inv_det[..., None, None]


def cholesky_psd3(cov: FloatArray) -> FloatArray:
    """Lower Cholesky factor of (..., 3, 3) symmetric positive SEMI-definite matrices.

    Written out per component; a zero pivot (zero noise, e.g. the paper's Case II) gives a
    zero column instead of an error, so sampling from a degenerate Gaussian returns its mean.
    """
    a00, a10, a20 = cov[..., 0, 0], cov[..., 1, 0], cov[..., 2, 0]
    a11, a21, a22 = cov[..., 1, 1], cov[..., 2, 1], cov[..., 2, 2]
    l00 = np.sqrt(np.maximum(a00, 0.0))
    safe00 = np.where(l00 > 0.0, l00, 1.0)
    l10 = np.where(l00 > 0.0, a10 / safe00, 0.0)
    l20 = np.where(l00 > 0.0, a20 / safe00, 0.0)
    l11 = np.sqrt(np.maximum(a11 - l10 * l10, 0.0))
    safe11 = np.where(l11 > 0.0, l11, 1.0)
    l21 = np.where(l11 > 0.0, (a21 - l20 * l10) / safe11, 0.0)
    l22 = np.sqrt(np.maximum(a22 - l20 * l20 - l21 * l21, 0.0))
    out = np.zeros(cov.shape)
    out[..., 0, 0] = l00
    out[..., 1, 0] = l10
    out[..., 2, 0] = l20
    out[..., 1, 1] = l11
    out[..., 2, 1] = l21
    out[..., 2, 2] = l22
    return out


def sample_gaussian(mean: FloatArray, cov: FloatArray, rng: np.random.Generator) -> FloatArray:
    """One draw per row from N(mean, cov) for poses: mean (M, 3), cov (M, 3, 3).

    The heading of the draw is wrapped. Used by FastSLAM 2.0 / CESLAM to sample the
    Eq. 8-9 proposal. LAPACK's Cholesky is used when every covariance is positive definite,
    :func:`cholesky_psd3` otherwise (zero motion noise).
    """
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        chol = cholesky_psd3(cov)
    eps = rng.standard_normal(mean.shape)
    out = mean + (chol @ eps[..., None])[..., 0]
    out[:, 2] = wrap_angle(out[:, 2])
    return out


# -- motion model (Eq. 3) ------------------------------------------------------------------


def compose(poses: FloatArray, increments: ArrayLike) -> FloatArray:
    """Apply robot-frame odometry increments to world poses (Eq. 3 without noise).

    ``x' = x + cos(th) dx - sin(th) dy``, ``y' = y + sin(th) dx + cos(th) dy``,
    ``th' = wrap(th + dtheta)`` (docs/developer/conventions.md). ``increments`` broadcasts
    against ``poses``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    inc = np.asarray(increments, dtype=np.float64)
    th = poses[..., 2]
    c, s = np.cos(th), np.sin(th)
    dx, dy = inc[..., 0], inc[..., 1]
    shape = poses.shape if inc.shape == (3,) else np.broadcast_shapes(poses.shape, inc.shape)
    out = np.empty(shape)
    out[..., 0] = poses[..., 0] + c * dx - s * dy
    out[..., 1] = poses[..., 1] + s * dx + c * dy
    head = th + inc[..., 2]
    out[..., 2] = np.pi - np.mod(np.pi - head, TWO_PI)  # wrap_angle, inlined
    return out


def sample_motion(
    poses: FloatArray,
    odometry: ArrayLike,
    variances: ArrayLike,
    rng: np.random.Generator,
) -> FloatArray:
    """Eq. 3: draw s_t^m ~ p(s_t | s_{t-1}^m, u_t) for every particle.

    The odometry increment ``u_t = (dx, dy, dtheta)`` (robot frame at the previous pose)
    gets independent zero-mean Gaussian noise of the given per-component ``variances`` for
    each particle, and the noisy increment is composed with the particle's pose. With all
    variances zero the result is the deterministic odometry prediction (no draws are made).
    """
    poses = np.asarray(poses, dtype=np.float64)
    odo = np.asarray(odometry, dtype=np.float64)
    var = np.asarray(variances, dtype=np.float64)
    if not (var > 0.0).any():
        return compose(poses, odo)
    noise = rng.standard_normal(poses.shape)
    noise *= np.sqrt(var)
    noise += odo
    return compose(poses, noise)


def motion_covariance(poses: FloatArray, variances: ArrayLike) -> FloatArray:
    """World-frame covariance (M, 3, 3) of the Eq. 3 sample around its mean.

    The position of Eq. 3 is linear in the increment noise (``x' = x + R(th) (u + e)``), so
    the covariance is exact: ``R(th) diag(var_dx, var_dy) R(th)^T`` for (x, y) and
    ``var_dtheta`` for the heading, with no cross term. This is the pose prior
    ``Sigma_{s_t, t-1}`` of Eq. 8-9.
    """
    poses = np.asarray(poses, dtype=np.float64)
    vx, vy, vt = (float(v) for v in np.asarray(variances, dtype=np.float64))
    if vx == vy:
        base = np.diag([vx, vx, vt])
        return np.broadcast_to(base, poses.shape[:-1] + (3, 3)).copy()
    out = np.zeros(poses.shape[:-1] + (3, 3))
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    out[..., 0, 0] = c * c * vx + s * s * vy
    out[..., 0, 1] = out[..., 1, 0] = c * s * (vx - vy)
    out[..., 1, 1] = s * s * vx + c * c * vy
    out[..., 2, 2] = vt
    return out


# -- measurement model g (Eq. 4) and its Jacobians (Eq. 7, Eq. 10) -----------------------


def _geometry(poses: FloatArray, landmarks: FloatArray):
    """Offsets, squared range (clamped) and range of landmarks from poses."""
    dx = landmarks[..., 0] - poses[..., 0]
    dy = landmarks[..., 1] - poses[..., 1]
    q = np.maximum(dx * dx + dy * dy, MIN_RANGE * MIN_RANGE)
    r = np.sqrt(q)
    return dx, dy, q, r


def predict_measurement(poses: ArrayLike, landmarks: ArrayLike) -> FloatArray:
    """Eq. 4: the sensor model ``z_hat = g(s, theta_k)`` = (range, bearing), shape (..., 2).

    ``range = |l - p|``, ``bearing = wrap(atan2(ly - y, lx - x) - th)``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    landmarks = np.asarray(landmarks, dtype=np.float64)
    dx, dy, _, r = _geometry(poses, landmarks)
    out = np.empty(r.shape + (2,))
    out[..., 0] = np.sqrt(dx * dx + dy * dy)
    out[..., 1] = wrap_angle(np.arctan2(dy, dx) - poses[..., 2])
    return out


def jacobian_landmark(poses: ArrayLike, landmarks: ArrayLike) -> FloatArray:
    """Eq. 7: ``H_theta = dg / d theta_k``, shape (..., 2, 2).

    ``[[dx/r, dy/r], [-dy/q, dx/q]]`` with ``q = r^2`` (r clamped to :data:`MIN_RANGE`).
    """
    poses = np.asarray(poses, dtype=np.float64)
    landmarks = np.asarray(landmarks, dtype=np.float64)
    dx, dy, q, r = _geometry(poses, landmarks)
    out = np.empty(r.shape + (2, 2))
    out[..., 0, 0] = dx / r
    out[..., 0, 1] = dy / r
    out[..., 1, 0] = -dy / q
    out[..., 1, 1] = dx / q
    return out


def jacobian_pose(poses: ArrayLike, landmarks: ArrayLike) -> FloatArray:
    """Eq. 10: ``H_s = dg / d s``, shape (..., 2, 3).

    ``[[-dx/r, -dy/r, 0], [dy/q, -dx/q, -1]]``: the position block is ``-H_theta``.
    """
    h_lm = jacobian_landmark(poses, landmarks)
    out = np.zeros(h_lm.shape[:-1] + (3,))
    out[..., :2] = -h_lm
    out[..., 1, 2] = -1.0
    return out


def innovation(z: ArrayLike, z_hat: ArrayLike) -> FloatArray:
    """``z - z_hat`` with the bearing difference wrapped to (-pi, pi]."""
    z = np.asarray(z, dtype=np.float64)
    z_hat = np.asarray(z_hat, dtype=np.float64)
    out = np.empty(np.broadcast_shapes(z.shape, z_hat.shape))
    out[..., 0] = z[..., 0] - z_hat[..., 0]
    out[..., 1] = wrap_angle(z[..., 1] - z_hat[..., 1])
    return out


def innovation_covariance(
    h_landmark: FloatArray,
    landmark_cov: FloatArray,
    noise_cov: ArrayLike,
    h_pose: FloatArray | None = None,
    pose_cov: FloatArray | None = None,
) -> FloatArray:
    """Eq. 6: ``V_k = H_theta Sigma_k H_theta^T + R``, shape (..., 2, 2).

    With ``h_pose`` and ``pose_cov`` the pose uncertainty is added,
    ``L_k = V_k + H_s Sigma_s H_s^T``: the innovation covariance "including the motion
    noise" that FastSLAM 2.0 uses for its importance weight and data association.
    """
    h = np.asarray(h_landmark, dtype=np.float64)
    v = h @ np.asarray(landmark_cov, dtype=np.float64) @ _t(h) + np.asarray(noise_cov)
    if h_pose is not None and pose_cov is not None:
        v = v + h_pose @ pose_cov @ _t(h_pose)
    return _symmetrise(v)


def log_likelihood(innov: ArrayLike, cov: FloatArray) -> FloatArray:
    """log of Eq. 5: ``-1/2 nu^T V^-1 nu - 1/2 log |2 pi V|`` for 2-D innovations ``nu``."""
    nu = np.asarray(innov, dtype=np.float64)
    a, b, c = cov[..., 0, 0], 0.5 * (cov[..., 0, 1] + cov[..., 1, 0]), cov[..., 1, 1]
    return _log_gauss2(nu[..., 0], nu[..., 1], a, b, c)


def likelihood(innov: ArrayLike, cov: FloatArray) -> FloatArray:
    """Eq. 5: ``p_k = |2 pi V_k|^{-1/2} exp(-1/2 nu^T V_k^-1 nu)``."""
    return np.exp(log_likelihood(innov, cov))


def _log_gauss2(n0, n1, a, b, c):
    """log N(nu; 0, [[a, b], [b, c]]) per component (Eq. 5 in log form)."""
    det = a * c - b * b
    det = np.maximum(det, _MIN_DET)
    d2 = (c * n0 * n0 + (a * n1 - 2.0 * b * n0) * n1) / det
    d2 += np.log(det)
    d2 *= -0.5
    d2 -= LOG_2PI
    return d2


def bearing_innovation(poses: FloatArray, dx: FloatArray, dy: FloatArray, bearing: ArrayLike):
    """``wrap(bearing - (atan2(dy, dx) - th))`` without any wrapping arithmetic.

    The innovation is the angle from the landmark direction d = (dx, dy) to the observed
    direction u = (cos(th + b), sin(th + b)), i.e. ``atan2(u x d, u . d)`` with the
    opposite sign, which ``atan2`` already returns in (-pi, pi].
    """
    phi = poses[..., 2] + bearing
    ux, uy = np.cos(phi), np.sin(phi)
    return np.arctan2(uy * dx - ux * dy, ux * dx + uy * dy)


def linearise(
    poses: FloatArray, landmarks: FloatArray, z: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Eq. 4, 7 and 10 at once: (innovation z - g (..., 2), H_theta (..., 2, 2), H_s (..., 2, 3)).

    Same values as :func:`innovation` of :func:`predict_measurement`,
    :func:`jacobian_landmark` and :func:`jacobian_pose`, sharing the geometry.
    """
    z = np.asarray(z, dtype=np.float64)
    dx, dy, q, r = _geometry(poses, landmarks)
    shape = r.shape
    innov = np.empty(shape + (2,))
    innov[..., 0] = z[..., 0] - r
    innov[..., 1] = bearing_innovation(poses, dx, dy, z[..., 1])
    inv_r = 1.0 / r
    inv_q = inv_r * inv_r
    h_lm = np.empty(shape + (2, 2))
    h_lm[..., 0, 0] = dx * inv_r
    h_lm[..., 0, 1] = dy * inv_r
    h_lm[..., 1, 0] = -dy * inv_q
    h_lm[..., 1, 1] = dx * inv_q
    h_s = np.empty(shape + (2, 3))
    np.negative(h_lm, out=h_s[..., :2])
    h_s[..., 0, 2] = 0.0
    h_s[..., 1, 2] = -1.0
    return innov, h_lm, h_s


def in_sensor_footprint(
    poses: FloatArray, landmarks: FloatArray, max_range: float, half_fov: float
) -> np.ndarray:
    """True where the predicted measurement (Eq. 4) lies within ``max_range`` and
    ``|bearing| <= half_fov``.

    Evaluated without the square root and ``atan2`` of Eq. 4: ``|d|^2 <= max_range^2`` and
    ``h . d >= |d| cos(half_fov)`` with ``h`` the heading direction.
    """
    return in_sensor_footprint_parts(
        poses[..., 0], poses[..., 1], poses[..., 2], landmarks[..., 0], landmarks[..., 1],
        max_range, half_fov,
    )


def in_sensor_footprint_parts(x, y, th, lx, ly, max_range: float, half_fov: float) -> np.ndarray:
    """:func:`in_sensor_footprint` on pose and landmark components (broadcast)."""
    dx = lx - x
    dy = ly - y
    q = dx * dx + dy * dy
    inside = q <= max_range * max_range
    if half_fov >= math.pi:
        return inside
    along = np.cos(th) * dx + np.sin(th) * dy
    cos2 = math.cos(half_fov) ** 2
    if half_fov <= 0.5 * math.pi:
        return inside & (along >= 0.0) & (along * along >= q * cos2)
    return inside & ((along >= 0.0) | (along * along <= q * cos2))


def association_log_likelihood(
    poses: FloatArray,
    landmarks: FloatArray,
    landmark_cov: FloatArray,
    z: FloatArray,
    noise_cov: FloatArray,
    pose_cov: FloatArray | None = None,
) -> FloatArray:
    """Eq. 4-7 (and 10) fused: log Eq. 5 of measurement ``z`` for every pose/landmark pair.

    Equal to ``log_likelihood(innovation(z, g), innovation_covariance(H_theta, Sigma, R
    [, H_s, Sigma_s]))``, computed by :func:`measurement_terms`. Shapes broadcast: poses
    (..., 3), landmarks (..., 2), landmark_cov (..., 2, 2), pose_cov (..., 3, 3) or None.
    """
    return measurement_terms(
        poses[..., 0], poses[..., 1], poses[..., 2],
        landmarks[..., 0], landmarks[..., 1],
        landmark_cov[..., 0, 0], landmark_cov[..., 0, 1], landmark_cov[..., 1, 1],
        z, noise_cov, pose_cov,
    ).log_lik


# -- component form: the filters' inner loops --------------------------------------------
#
# Data association evaluates Eq. 4-7 for all particles x all candidate landmarks, and each
# observation then refines every particle's pose (Eq. 8-9) or updates its landmark
# (Eq. 11-13). With 2x2 and 3x3 matrices per particle, per-component arithmetic on (M, K)
# arrays is far cheaper than stacking matrices, and the association's intermediate values
# (offsets, innovation, innovation covariance) are reused by the update of the matched
# landmark instead of being computed twice. The matrix-form functions above are the
# reference these are tested against.


class MeasurementTerms(NamedTuple):
    """Eq. 4-7 (and 10) of a measurement for pose/landmark pairs, per component.

    ``dx, dy`` landmark minus pose position; ``q = |d|^2`` and ``r = |d|`` (clamped to
    :data:`MIN_RANGE`); ``n0, n1`` the innovation ``z - g`` (Eq. 4; bearing wrapped);
    ``v00, v01, v11`` the innovation covariance (Eq. 6, plus ``H_s Sigma_s H_s^T`` when a
    pose covariance was given); ``log_lik`` log Eq. 5. The Jacobians are
    ``H_theta = [[dx/r, dy/r], [-dy/q, dx/q]]`` (Eq. 7) and ``H_s = [-H_theta | (0, -1)^T]``
    (Eq. 10).
    """

    dx: FloatArray
    dy: FloatArray
    q: FloatArray
    r: FloatArray
    n0: FloatArray
    n1: FloatArray
    v00: FloatArray
    v01: FloatArray
    v11: FloatArray
    log_lik: FloatArray | None

    def take(self, index: IntArray) -> MeasurementTerms:
        """The terms of the pairs at flat ``index``."""
        return MeasurementTerms(*(None if a is None else a.take(index)
                                  for a in self))


def measurement_terms(
    x, y, th, lx, ly, s00, s01, s11, z: FloatArray, noise_cov: FloatArray, pose_cov=None,
    with_log_lik: bool = True,
) -> MeasurementTerms:
    """Eq. 4-7 (with Eq. 10 when ``pose_cov`` is given) and log Eq. 5, per component.

    ``with_log_lik=False`` skips Eq. 5 (``log_lik`` is None) when only the update needs the
    terms.

    Pose components ``x, y, th``, landmark mean ``lx, ly`` and covariance ``s00, s01, s11``
    broadcast against each other; ``pose_cov`` (..., 3, 3) broadcasts too. With S = Sigma_k:
    ``H S H^T = [[d.Sd / q, (d x Sd) / (r q)], [., (q tr S - d.Sd) / q^2]]``, plus R, plus
    the pose term of :func:`pose_term` when ``pose_cov`` is given.
    """
    dx = lx - x
    dy = ly - y
    q = np.maximum(dx * dx + dy * dy, MIN_RANGE * MIN_RANGE)
    r = np.sqrt(q)
    n0 = z[0] - r
    phi = th + z[1]
    ux, uy = np.cos(phi), np.sin(phi)
    n1 = np.arctan2(uy * dx - ux * dy, ux * dx + uy * dy)
    sd0 = s00 * dx + s01 * dy  # S d
    sd1 = s01 * dx + s11 * dy
    dsd = dx * sd0 + dy * sd1
    cross = dx * sd1 - dy * sd0
    tang = (s00 + s11) * q - dsd
    v00 = dsd / q + noise_cov[0, 0]
    v01 = cross / (r * q) + noise_cov[0, 1]
    v11 = tang / (q * q) + noise_cov[1, 1]
    if pose_cov is not None:
        e00, e01, e11 = pose_term(dx, dy, q, r, pose_cov)
        v00, v01, v11 = v00 + e00, v01 + e01, v11 + e11
    log_lik = _log_gauss2(n0, n1, v00, v01, v11) if with_log_lik else None
    return MeasurementTerms(dx, dy, q, r, n0, n1, v00, v01, v11, log_lik)


def _inv_sym2(a: FloatArray, b: FloatArray, c: FloatArray):
    """Components of the inverse of [[a, b], [b, c]] (positive determinant)."""
    inv_det = 1.0 / np.maximum(a * c - b * b, _MIN_DET)
    return c * inv_det, -b * inv_det, a * inv_det


def refine_pose_terms(
    pose_mean: FloatArray, pose_cov: FloatArray, t: MeasurementTerms, with_cov: bool = True
) -> tuple[FloatArray, FloatArray | None]:
    """Eq. 8-9 from :class:`MeasurementTerms` computed WITH the pose covariance.

    The same Kalman form as :func:`refine_pose`: ``K = Sigma_s H_s^T L^-1`` with ``L`` the
    terms' innovation covariance (``H_s Sigma_s H_s^T + V``), ``mu' = mu + K nu``,
    ``Sigma' = Sigma_s - K (Sigma_s H_s^T)^T`` (symmetrised; None if not ``with_cov``).
    Shapes (M, 3), (M, 3, 3), (M,).
    """
    inv_r = 1.0 / t.r
    inv_q = inv_r * inv_r
    a, b = (t.dx * inv_r)[:, None], (t.dy * inv_r)[:, None]  # H_theta row 0 = (a, b)
    c, d = (t.dy * inv_q)[:, None], (t.dx * inv_q)[:, None]  # H_theta row 1 = (-c, d)
    p_x, p_y, p_t = pose_cov[:, :, 0], pose_cov[:, :, 1], pose_cov[:, :, 2]
    # Sigma_s H_s^T = -[col0 | col1] with H_s = [[-a, -b, 0], [c, -d, -1]].
    col0 = p_x * a + p_y * b
    col1 = p_y * d - p_x * c + p_t
    i00, i01, i11 = _inv_sym2(t.v00, t.v01, t.v11)
    i00, i01, i11 = i00[:, None], i01[:, None], i11[:, None]
    k0 = col0 * i00 + col1 * i01  # -K = [col0 | col1] L^-1
    k1 = col0 * i01 + col1 * i11
    mean = pose_mean - k0 * t.n0[:, None] - k1 * t.n1[:, None]
    mean[:, 2] = wrap_angle(mean[:, 2])
    if not with_cov:
        return mean, None
    cov = pose_cov - (k0[:, :, None] * col0[:, None, :] + k1[:, :, None] * col1[:, None, :])
    return mean, _symmetrise(cov)


def ekf_update_terms(
    mean: FloatArray, cov: FloatArray, t: MeasurementTerms, noise_cov: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Eq. 11-13 from :class:`MeasurementTerms` computed WITHOUT the pose covariance (so
    ``v`` is Eq. 6), per component; the same values as :func:`ekf_update` up to round-off.

    Eq. 13 is evaluated as ``Sigma - K V K^T = Sigma - A V^-1 A^T`` with ``A = Sigma H^T``
    (equal to ``(I - K H) Sigma`` for the Kalman gain of Eq. 11), which is symmetric by
    construction and, for these 2x2 blocks, needs a third of the arithmetic of the Joseph
    form used by the matrix reference :func:`ekf_update`. ``noise_cov`` is not needed (it
    is inside ``v``) and kept for the signature.

    Shapes: mean (N, 2), cov (N, 2, 2), terms (N,). Returns (mean (N, 2), cov (N, 2, 2)).
    """
    inv_r = 1.0 / t.r
    inv_q = inv_r * inv_r
    a, b = t.dx * inv_r, t.dy * inv_r  # H_theta = [[a, b], [-c, d]]
    c, d = t.dy * inv_q, t.dx * inv_q
    s00, s01, s11 = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    w00, w01, w11 = _inv_sym2(t.v00, t.v01, t.v11)
    a00, a01 = s00 * a + s01 * b, s01 * d - s00 * c  # A = Sigma H^T
    a10, a11 = s01 * a + s11 * b, s11 * d - s01 * c
    k00, k01 = a00 * w00 + a01 * w01, a00 * w01 + a01 * w11  # Eq. 11: K = A V^-1
    k10, k11 = a10 * w00 + a11 * w01, a10 * w01 + a11 * w11
    out_mean = np.empty_like(mean)
    out_mean[:, 0] = mean[:, 0] + k00 * t.n0 + k01 * t.n1  # Eq. 12
    out_mean[:, 1] = mean[:, 1] + k10 * t.n0 + k11 * t.n1
    out = np.empty_like(cov)  # Eq. 13
    out[:, 0, 0] = s00 - (k00 * a00 + k01 * a01)
    off = s01 - (k00 * a10 + k01 * a11)
    out[:, 0, 1] = off
    out[:, 1, 0] = off
    out[:, 1, 1] = s11 - (k10 * a10 + k11 * a11)
    return out_mean, out


# -- pose refinement (Eq. 8-9) and landmark EKF (Eq. 11-13) ------------------------------


def refine_pose(
    pose_mean: FloatArray,
    pose_cov: FloatArray,
    h_pose: FloatArray,
    v: FloatArray,
    innov: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Eq. 8-9: the per-particle Gaussian of the pose given one associated measurement.

    Eq. 8 ``Sigma' = [H_s^T V^-1 H_s + Sigma^-1]^-1`` and Eq. 9
    ``mu' = Sigma' H_s^T V^-1 (z - z_hat) + mu`` are evaluated in their equivalent Kalman
    form (matrix inversion lemma): ``K = Sigma H_s^T (H_s Sigma H_s^T + V)^-1`` (which equals
    ``Sigma' H_s^T V^-1``), ``mu' = mu + K nu`` and ``Sigma' = Sigma - K H_s Sigma``,
    symmetrised. This never inverts ``Sigma``, so a zero motion noise (Case II) is fine. (The
    pose covariance is only sampled from, by a Cholesky factorisation that tolerates
    semi-definite input, so the cheaper standard form is used here; the landmark
    covariances, which are inverted, use the Joseph form in :func:`ekf_update`.)

    Shapes: pose_mean (M, 3), pose_cov (M, 3, 3), h_pose (M, 2, 3), v (M, 2, 2) (Eq. 6,
    without the pose term), innov (M, 2). Returns (mean (M, 3), cov (M, 3, 3)).
    """
    sht = pose_cov @ np.ascontiguousarray(_t(h_pose))
    gain = sht @ inv2(h_pose @ sht + v)
    mean = pose_mean + (gain @ innov[..., None])[..., 0]
    mean[..., 2] = wrap_angle(mean[..., 2])
    cov = pose_cov - gain @ np.ascontiguousarray(_t(sht))
    return mean, _symmetrise(cov)


def ekf_update(
    mean: FloatArray,
    cov: FloatArray,
    h_landmark: FloatArray,
    v: FloatArray,
    noise_cov: FloatArray,
    innov: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Eq. 11-13: the landmark EKF update.

    Eq. 11 ``K = Sigma H^T V^-1``; Eq. 12 ``mu' = mu + K (z - z_hat)``; Eq. 13
    ``Sigma' = (I - K H) Sigma``, computed in the Joseph form
    ``(I - K H) Sigma (I - K H)^T + K R K^T`` (equal in exact arithmetic, and it keeps the
    covariance symmetric positive definite under round-off).

    Shapes: mean (N, 2), cov (N, 2, 2), h_landmark (N, 2, 2), v (N, 2, 2) (Eq. 6),
    noise_cov R (2, 2), innov (N, 2).
    """
    gain = cov @ _t(h_landmark) @ inv2(v)
    new_mean = mean + (gain @ innov[..., None])[..., 0]
    i_kh = np.eye(2) - gain @ h_landmark
    new_cov = i_kh @ cov @ _t(i_kh) + gain @ noise_cov @ _t(gain)
    return new_mean, _symmetrise(new_cov)


def init_landmark(
    poses: FloatArray, z: ArrayLike, noise_cov: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Initialise landmarks from measurements: the inverse of g (Eq. 4).

    ``mu = (x + r cos(th + b), y + r sin(th + b))``; ``Sigma = G R G^T`` with
    ``G = d mu / d z = [[cos phi, -r sin phi], [sin phi, r cos phi]]`` (``phi = th + b``),
    i.e. ``H_theta^-1 R H_theta^-T``. Shapes: poses (..., 3), z (..., 2) broadcast.
    """
    poses = np.asarray(poses, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    r, phi = z[..., 0], poses[..., 2] + z[..., 1]
    c, s = np.cos(phi), np.sin(phi)
    shape = np.broadcast_shapes(poses.shape[:-1], z.shape[:-1])
    mean = np.empty(shape + (2,))
    mean[..., 0] = poses[..., 0] + r * c
    mean[..., 1] = poses[..., 1] + r * s
    g = np.empty(shape + (2, 2))
    g[..., 0, 0] = c
    g[..., 0, 1] = -r * s
    g[..., 1, 0] = s
    g[..., 1, 1] = r * c
    return mean, _symmetrise(g @ np.asarray(noise_cov) @ _t(g))


# -- weights, effective sample size (Eq. 14-15), population (Eq. 16), resampling ---------


def normalise_log_weights(log_weights: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Normalised (log_weights, weights), computed stably in log space.

    If no weight is usable (all -inf, or NaN/+inf present: every particle's likelihood
    underflowed or the input was broken), the weights are reset to uniform: the step
    carried no information to tell the particles apart.
    """
    lw = np.asarray(log_weights, dtype=np.float64)
    n = lw.shape[0]
    if n == 0:
        return lw.copy(), lw.copy()
    top = lw.max()  # NaN propagates into top
    if not math.isfinite(top):
        uniform = np.full(n, -math.log(n))
        return uniform, np.full(n, 1.0 / n)
    w = np.exp(lw - top)
    total = float(np.sum(w))
    out_lw = lw - (top + math.log(total))
    return out_lw, w / total


def effective_sample_size(log_weights: ArrayLike) -> float:
    """Eq. 14-15: ``ESS = M / (1 + cv^2)``, ``cv^2 = (1/M) sum (M w_i - 1)^2``.

    With normalised weights ``cv^2 = M sum w_i^2 - 1``, so ``ESS = 1 / sum w_i^2``; that form
    is used, from log weights (no underflow). The result lies in [1, M].
    """
    _, w = normalise_log_weights(log_weights)
    if w.shape[0] == 0:
        return 0.0
    ess = 1.0 / float(np.dot(w, w))
    return float(min(max(ess, 1.0), float(w.shape[0])))


def population_size(ess: float, m_current: int, m_min: int, m_max: int) -> int:
    """Eq. 16: ``P = M_max + ESS * slope`` with ``slope = -(M_max - M_min) / E``, E = M.

    P is M_max for degenerate weights (ESS near 0) and M_min for uniform ones (ESS = M);
    rounded half up and clipped to [M_min, M_max]
    (docs/paper-reading.md#effective-sample-size-and-population).
    """
    if m_current <= 0:
        return int(m_max)
    slope = -(m_max - m_min) / float(m_current)
    p = math.floor(m_max + ess * slope + 0.5)
    return int(min(max(p, m_min), m_max))


def low_variance_resample(weights: ArrayLike, n_out: int, rng: np.random.Generator) -> IntArray:
    """Systematic (low-variance) resampling: ``n_out`` indices into ``weights``.

    One uniform draw ``r ~ U[0, 1/n_out)`` from ``rng``; index ``i`` is chosen for every
    pointer ``r + k / n_out`` that falls in its slice of the cumulative weights. Particles of
    zero weight are never chosen; the indices come out sorted.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or w.shape[0] == 0:
        raise ValueError(f"weights must be a non-empty 1-D array, got shape {w.shape}")
    cum = np.cumsum(w)
    total = cum[-1]
    if not (math.isfinite(total) and total > 0.0):
        raise ValueError(f"weights must have a positive finite sum, got {w!r}")
    cum /= total
    cum[-1] = 1.0
    pointers = (rng.random() + np.arange(n_out)) / n_out
    idx = np.searchsorted(cum, pointers, side="left")
    np.minimum(idx, w.shape[0] - 1, out=idx)
    return idx.astype(np.int64, copy=False)


# -- one step's observations at once ---------------------------------------------------
#
# A step's J observations are associated and fused together: the parts of Eq. 4-7 that do
# not depend on the measurement (geometry, Jacobians, innovation covariance and its inverse)
# are computed once per pose/landmark pair, the innovations and Eq. 5 for all J x pairs in
# one broadcast, and the pose refinement of all matched observations in one joint Kalman
# update. The cost of a step is then a fixed number of numpy calls, whatever J is.


class PairTerms(NamedTuple):
    """The measurement-independent part of Eq. 4-7 (and 10) for pose/landmark pairs.

    ``dx, dy, q, r`` as in :class:`MeasurementTerms`; ``alpha = atan2(dy, dx)`` the world
    direction of the landmark (the predicted bearing is ``alpha - theta``); ``v00, v01,
    v11`` Eq. 6 (landmark
    covariance and R); ``i00, i01, i11`` the inverse of the association covariance (Eq. 6,
    plus ``H_s Sigma_s H_s^T`` when a pose covariance was given) and ``log_norm`` its
    ``-1/2 log |2 pi L|``, so that log Eq. 5 of an innovation is one quadratic form;
    ``l00, l01, l11`` that covariance L itself.
    """

    dx: FloatArray
    dy: FloatArray
    q: FloatArray
    r: FloatArray
    alpha: FloatArray
    v00: FloatArray
    v01: FloatArray
    v11: FloatArray
    l00: FloatArray
    l01: FloatArray
    l11: FloatArray
    i00: FloatArray
    i01: FloatArray
    i11: FloatArray
    log_norm: FloatArray

    def take(self, index: IntArray) -> PairTerms:
        """The terms of the pairs at flat ``index``."""
        return PairTerms(*(a.take(index) for a in self))


def pair_terms(
    x, y, th, lx, ly, s00, s01, s11, noise_cov: FloatArray, pose_cov=None,
    isotropic_pose_var: tuple[float, float] | None = None,
) -> PairTerms:
    """Eq. 4, 6, 7 (and 10) of pose/landmark pairs, per component, before any measurement.

    Arguments broadcast like :func:`measurement_terms`; ``pose_cov`` (..., 3, 3) adds the
    pose term ``H_s Sigma_s H_s^T`` to the association covariance (the V of Eq. 6 itself is
    returned without it). ``isotropic_pose_var = (var_xy, var_theta)`` does the same for
    ``Sigma_s = diag(var_xy, var_xy, var_theta)`` (the motion covariance of equal x/y
    noise), where the rows of H_theta are orthogonal and the term is
    ``[[var_xy, 0], [0, var_xy / q + var_theta]]``.
    """
    dx = lx - x
    dy = ly - y
    q = np.maximum(dx * dx + dy * dy, MIN_RANGE * MIN_RANGE)
    r = np.sqrt(q)
    inv_q = 1.0 / q
    sd0 = s00 * dx + s01 * dy
    sd1 = s01 * dx + s11 * dy
    dsd = dx * sd0 + dy * sd1
    v00 = dsd * inv_q + noise_cov[0, 0]
    v01 = (dx * sd1 - dy * sd0) * (inv_q / r) + noise_cov[0, 1]
    v11 = ((s00 + s11) * q - dsd) * (inv_q * inv_q) + noise_cov[1, 1]
    if isotropic_pose_var is not None:
        e00, e11 = isotropic_pose_term(q, *isotropic_pose_var)
        a, b, c = v00 + e00, v01, v11 + e11
    elif pose_cov is None:
        a, b, c = v00, v01, v11
    else:
        e00, e01, e11 = pose_term(dx, dy, q, r, pose_cov)
        a, b, c = v00 + e00, v01 + e01, v11 + e11
    det = np.maximum(a * c - b * b, _MIN_DET)
    inv_det = 1.0 / det
    log_norm = -0.5 * np.log(det) - LOG_2PI
    return PairTerms(dx, dy, q, r, np.arctan2(dy, dx), v00, v01, v11, a, b, c, c * inv_det,
                     -b * inv_det, a * inv_det, log_norm)


def pose_term(dx, dy, q, r, pose_cov: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Components (00, 01, 11) of ``H_s Sigma_s H_s^T`` (Eq. 10) for pairs with landmark
    offset (dx, dy), squared range q and range r; ``pose_cov`` (..., 3, 3) broadcasts.

    ``H_s = [-H_theta | e]`` with e = (0, -1): the position block P of Sigma_s gives
    ``H_theta P H_theta^T`` (the form of Eq. 6's landmark term), the heading column p and
    variance s_tt add ``-(H_theta p) e^T - e (H_theta p)^T + s_tt e e^T``."""
    inv_q = 1.0 / q
    p00, p01, p11 = pose_cov[..., 0, 0], pose_cov[..., 0, 1], pose_cov[..., 1, 1]
    p02, p12 = pose_cov[..., 0, 2], pose_cov[..., 1, 2]
    pd0 = p00 * dx + p01 * dy
    pd1 = p01 * dx + p11 * dy
    dpd = dx * pd0 + dy * pd1
    cross = dx * pd1 - dy * pd0 + q * (dx * p02 + dy * p12)
    tang = (p00 + p11) * q - dpd + q * (2.0 * (dx * p12 - dy * p02) + q * pose_cov[..., 2, 2])
    return dpd * inv_q, cross * (inv_q / r), tang * (inv_q * inv_q)


def isotropic_pose_term(q, var_xy: float, var_theta: float):
    """Components (00, 11) of ``H_s Sigma_s H_s^T`` for ``Sigma_s = diag(var_xy, var_xy,
    var_theta)`` (the rows of H_theta are orthogonal; the 01 component is zero)."""
    return var_xy, var_xy / q + var_theta


def pair_innovations(th, t: PairTerms, z: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Innovations ``z_j - g`` (Eq. 4) of every measurement of ``z`` (J, 2) against every
    pair: (range part, bearing part), each of shape (J,) + the pairs' shape.

    ``th`` is the pairs' pose heading (broadcasting against ``t.dx``). The bearing part
    ``(th + b_j) - alpha`` is wrapped by subtracting the nearest multiple of 2 pi, into
    [-pi, pi] (-pi only for an exact half turn, where the sign does not matter to Eq. 5).
    """
    lead = (z.shape[0],) + (1,) * np.ndim(t.dx)
    n0 = z[:, 0].reshape(lead) - t.r
    n1 = (th + z[:, 1].reshape(lead)) - t.alpha
    turns = n1 * (1.0 / TWO_PI)
    np.rint(turns, out=turns)
    turns *= TWO_PI
    n1 -= turns
    return n0, n1


def pair_log_likelihood(n0: FloatArray, n1: FloatArray, t: PairTerms) -> FloatArray:
    """log Eq. 5 of innovations (n0, n1) with the pairs' association covariance."""
    d2 = t.i00 * n0  # i00 n0^2 + 2 i01 n0 n1 + i11 n1^2, in place on the (J, ...) arrays
    tmp = t.i01 * n1
    tmp *= 2.0
    d2 += tmp
    d2 *= n0
    np.multiply(t.i11, n1, out=tmp)
    tmp *= n1
    d2 += tmp
    d2 *= -0.5
    d2 += t.log_norm
    return d2


def _inv_spd3(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Inverse and determinant of symmetric positive definite (M, 3, 3) matrices, by the
    adjugate (cheaper than batched LAPACK calls for 3 x 3)."""
    t00, t01, t02 = t[:, 0, 0], t[:, 0, 1], t[:, 0, 2]
    t11, t12, t22 = t[:, 1, 1], t[:, 1, 2], t[:, 2, 2]
    c00 = t11 * t22 - t12 * t12
    c01 = t02 * t12 - t01 * t22
    c02 = t01 * t12 - t02 * t11
    det = t00 * c00 + t01 * c01 + t02 * c02
    inv = np.empty_like(t)
    inv[:, 0, 0] = c00
    inv[:, 0, 1] = inv[:, 1, 0] = c01
    inv[:, 0, 2] = inv[:, 2, 0] = c02
    inv[:, 1, 1] = t00 * t22 - t02 * t02
    inv[:, 1, 2] = inv[:, 2, 1] = t01 * t02 - t00 * t12
    inv[:, 2, 2] = t00 * t11 - t01 * t01
    inv /= det[:, None, None]
    return inv, det


def motion_covariance_sqrt(poses: FloatArray, variances: ArrayLike) -> FloatArray:
    """A square root C (M, 3, 3) of :func:`motion_covariance`: ``C C^T = Sigma_s``.

    ``C = [R(th) diag(sd_x, sd_y)] (+) sd_theta``; with zero variances C is zero.
    """
    poses = np.asarray(poses, dtype=np.float64)
    sx, sy, st = (math.sqrt(max(float(v), 0.0)) for v in np.asarray(variances, np.float64))
    out = np.zeros(poses.shape[:-1] + (3, 3))
    if sx == sy:
        out[..., 0, 0] = sx
        out[..., 1, 1] = sx
    else:
        c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
        out[..., 0, 0] = c * sx
        out[..., 0, 1] = -s * sy
        out[..., 1, 0] = s * sx
        out[..., 1, 1] = c * sy
    out[..., 2, 2] = st
    return out


def refine_pose_joint(
    pose_mean: FloatArray,
    pose_cov_sqrt: FloatArray,
    h_pose: FloatArray,
    v_inv: FloatArray,
    innov: FloatArray,
    log_det_v: FloatArray | None = None,
    with_cov: bool = True,
) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """Eq. 8-9 for several measurements of one step at once, and their joint likelihood.

    ``h_pose`` (M, J, 2, 3) holds the H_s (Eq. 10) of each measurement, ``v_inv``
    (M, J, 2, 2) the inverse of its Eq. 6 covariance V (ZERO for a measurement not to be
    used) and ``innov`` (M, J, 2) its innovation, all linearised at ``pose_mean``; the pose
    prior is ``Sigma = C C^T`` with ``C = pose_cov_sqrt`` (M, 3, 3), or ``C = diag(c)``
    for a vector ``c`` (3,) (the same for every particle). The result equals
    applying Eq. 8-9 measurement by measurement at that linearisation point (Kalman form):
    with ``G = H C`` and ``T = I + G^T V^-1 G`` (3 x 3), the matrix inversion lemma gives
    ``mu' = mu + C T^-1 G^T V^-1 nu`` and ``Sigma' = C T^-1 C^T``. Only a 3 x 3 matrix per
    particle is inverted, whatever J is, Sigma itself never is (zero motion noise: C = 0,
    nothing moves), and the block-diagonal V is handled block by block.

    With ``log_det_v`` (M, J) (log |V| of each used measurement, 0 for the others) the
    joint log-likelihood ``log N(nu; 0, H Sigma H^T + V)`` of the used measurements is
    returned too, from ``nu^T S^-1 nu = nu^T V^-1 nu - g^T T^-1 g`` (``g = G^T V^-1 nu``)
    and ``|S| = |V| |T|``: the weight "that includes the motion noise" of them all.

    Returns (mean (M, 3), cov (M, 3, 3) or None, log-likelihood (M,) or None).
    """
    m, n_obs = h_pose.shape[:2]
    diagonal = pose_cov_sqrt.ndim == 1
    g = h_pose * pose_cov_sqrt if diagonal else h_pose @ pose_cov_sqrt[:, None]  # H C
    wg = v_inv @ g  # V^-1 G per block
    wnu = (v_inv @ innov[..., None])[..., 0]  # (M, J, 2) = V^-1 nu
    g_flat = g.reshape(m, 2 * n_obs, 3)
    t = np.swapaxes(g_flat, 1, 2) @ wg.reshape(m, 2 * n_obs, 3)
    t += np.eye(3)
    gv = np.einsum("mki,mk->mi", g_flat, wnu.reshape(m, 2 * n_obs))  # G^T V^-1 nu
    t_inv, det_t = _inv_spd3(t)
    t_inv_g = (t_inv @ gv[..., None])[..., 0]
    if diagonal:
        mean = pose_mean + pose_cov_sqrt * t_inv_g
    else:
        mean = pose_mean + (pose_cov_sqrt @ t_inv_g[..., None])[..., 0]
    mean[:, 2] = wrap_angle(mean[:, 2])
    cov = None
    if with_cov:
        if diagonal:  # C T^-1 C^T, symmetric as T^-1 is
            cov = t_inv * (pose_cov_sqrt[:, None] * pose_cov_sqrt[None, :])
        else:
            cov = _symmetrise(pose_cov_sqrt @ t_inv @ np.swapaxes(pose_cov_sqrt, -1, -2))
    log_lik = None
    if log_det_v is not None:
        used = v_inv.reshape(m, n_obs, 4).any(axis=2).sum(axis=1)
        maha = np.einsum("mjk,mjk->m", innov, wnu) - np.einsum("mi,mi->m", gv, t_inv_g)
        log_lik = -0.5 * (maha + log_det_v.sum(axis=1) + np.log(det_t) + 2.0 * used * LOG_2PI)
    return mean, cov, log_lik
