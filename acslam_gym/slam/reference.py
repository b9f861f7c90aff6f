"""The four filters written plainly, one particle at a time, in the paper's matrix forms.

This module is the readable reference of the FastSLAM family: a Python loop over particles,
each holding its pose and its own list of landmark Gaussians, and each equation a few lines
of 2x2 / 3x3 matrix algebra with numpy (in the spirit of PythonRobotics' FastSLAM). It is
slow, and it is not what the filters run: the tests use it as the oracle of the compiled
kernels of :mod:`.kernels` (equation by equation, and over whole runs: given the same
random draws, :class:`ReferenceFilter` and :class:`acslam_gym.slam.filters.SLAMFilter`
produce the same particles within float round-off), and ``scripts/bench_slam.py`` times it
beside them.

The semantics are those of :mod:`.filters` (whose docstring explains every choice): the same
flags, the same order of random draws (Eq. 3 noise (M, 3), proposal draw (M, 3), one
uniform for resampling), the same association rule and gate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .params import SLAMParams
from .types import FloatArray, IntArray

#: The decay of provisional landmarks acts on a particle's newest slots only, this many (a
#: landmark is appended when made); the compiled kernels use the same bound.
DECAY_WINDOW = 128

#: Predicted ranges are clamped to this (m) before dividing by them.
MIN_RANGE = 1e-6
LOG_2PI = math.log(2.0 * math.pi)


def wrap(a: ArrayLike) -> FloatArray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)


# -- Eq. 3: motion model ----------------------------------------------------------------


def compose(pose: ArrayLike, increment: ArrayLike) -> FloatArray:
    """Eq. 3 without noise: a robot-frame increment (dx, dy, dtheta) applied to world poses
    (..., 3) (broadcasting)."""
    pose = np.asarray(pose, dtype=np.float64)
    inc = np.asarray(increment, dtype=np.float64)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    out = np.empty(np.broadcast_shapes(pose.shape, inc.shape))
    out[..., 0] = pose[..., 0] + c * inc[..., 0] - s * inc[..., 1]
    out[..., 1] = pose[..., 1] + s * inc[..., 0] + c * inc[..., 1]
    out[..., 2] = wrap(pose[..., 2] + inc[..., 2])
    return out


def motion_covariance(theta: float, variances: ArrayLike) -> FloatArray:
    """Covariance (3, 3) of the Eq. 3 draw in the world frame: ``R(th) diag(var_dx, var_dy)
    R(th)^T`` for the position, ``var_dtheta`` for the heading (the prior of Eq. 8-9)."""
    var = np.asarray(variances, dtype=np.float64)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    out = np.zeros((3, 3))
    out[:2, :2] = rot @ np.diag(var[:2]) @ rot.T if var[0] != var[1] else np.eye(2) * var[0]
    out[2, 2] = var[2]
    return out


# -- Eq. 4-7 and 10 -----------------------------------------------------------------------


def predict_measurement(pose: ArrayLike, landmark: ArrayLike) -> FloatArray:
    """Eq. 4: ``g(s, theta) = (|l - p|, wrap(atan2(ly - y, lx - x) - th))``, shape (..., 2)."""
    pose = np.asarray(pose, dtype=np.float64)
    lm = np.asarray(landmark, dtype=np.float64)
    d = lm[..., :2] - pose[..., :2]
    out = np.empty(np.broadcast_shapes(pose.shape[:-1], lm.shape[:-1]) + (2,))
    out[..., 0] = np.hypot(d[..., 0], d[..., 1])
    out[..., 1] = wrap(np.arctan2(d[..., 1], d[..., 0]) - pose[..., 2])
    return out


def jacobians(pose: FloatArray, landmark: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. 7 ``H_theta = dg / d theta`` (2, 2) and Eq. 10 ``H_s = dg / d s`` (2, 3)."""
    dx, dy = landmark[0] - pose[0], landmark[1] - pose[1]
    q = max(dx * dx + dy * dy, MIN_RANGE**2)
    r = math.sqrt(q)
    h_lm = np.array([[dx / r, dy / r], [-dy / q, dx / q]])
    h_s = np.array([[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]])
    return h_lm, h_s


def innovation(z: FloatArray, z_hat: FloatArray) -> FloatArray:
    """``z - z_hat`` with the bearing wrapped."""
    return np.array([z[0] - z_hat[0], float(wrap(z[1] - z_hat[1]))])


def log_likelihood(nu: FloatArray, cov: FloatArray) -> float:
    """log of Eq. 5: ``-1/2 nu^T V^-1 nu - 1/2 log |2 pi V|``."""
    return float(-0.5 * nu @ np.linalg.solve(cov, nu) - 0.5 * math.log(np.linalg.det(cov))
                 - LOG_2PI)


def gaussian(cov: FloatArray) -> tuple[FloatArray, float]:
    """The parts of Eq. 5 that do not depend on the innovation: ``(V^-1, -1/2 log |2 pi V|)``
    (computed once per landmark pair, for all of a step's observations)."""
    return np.linalg.inv(cov), -0.5 * math.log(np.linalg.det(cov)) - LOG_2PI


def log_likelihood_from(nu: FloatArray, cov_inv: FloatArray, log_norm: float) -> float:
    """log Eq. 5 of ``nu`` from :func:`gaussian`."""
    return float(-0.5 * nu @ cov_inv @ nu + log_norm)


def in_gate(pose: FloatArray, landmark: FloatArray, max_range: float, half_fov: float) -> bool:
    """The CESLAM / ACSLAM gate: Eq. 4 of the landmark inside range and FOV."""
    z_hat = predict_measurement(pose, landmark)
    return bool(z_hat[0] <= max_range and abs(z_hat[1]) <= half_fov)


# -- Eq. 5 association, Eq. 8-9 proposal, Eq. 11-13 update -------------------------------


#: ``associate`` codes of an observation without a match (as in :mod:`.kernels`).
NEW_LANDMARK, REJECTED = -1, -2


def mahalanobis(nu: FloatArray, cov_inv: FloatArray) -> float:
    """``nu^T V^-1 nu``: the squared Mahalanobis distance of Eq. 5's exponent."""
    return float(nu @ cov_inv @ nu)


def associate(ll: FloatArray, d2: FloatArray, log_p0: float, gate_d2: float,
              new_d2: float) -> list[int]:
    """Joint association of one particle's step (``ll``, ``d2``: log Eq. 5 and Mahalanobis
    distance^2 of each observation (row) against each candidate (column)): of all the
    one-to-one assignments of observations to candidates inside the chi-square gate
    (``d2 <= gate_d2``) and above p0, the one of largest joint likelihood (matched: ``ll``,
    unmatched: ``log_p0``), found by trying them all. An unmatched observation is
    NEW_LANDMARK when its d^2 to every candidate exceeds ``new_d2``, else REJECTED."""
    n_obs, n_cand = ll.shape
    allowed = [[c for c in range(n_cand) if d2[j, c] <= gate_d2 and ll[j, c] > log_p0]
               for j in range(n_obs)]
    best_total, best_match = 0.0, [-1] * n_obs

    def search(j: int, chosen: list[int], total: float) -> None:
        nonlocal best_total, best_match
        if j == n_obs:
            if total > best_total:
                best_total, best_match = total, chosen.copy()
            return
        search(j + 1, chosen + [-1], total)
        for c in allowed[j]:
            if c not in chosen:
                search(j + 1, chosen + [c], total + ll[j, c] - log_p0)

    search(0, [], 0.0)
    out = []
    for j, c in enumerate(best_match):
        if c >= 0:
            out.append(c)
        else:
            nearest = min(d2[j].tolist(), default=math.inf)
            out.append(NEW_LANDMARK if nearest > new_d2 else REJECTED)
    return out


def proposal(mean: FloatArray, cov: FloatArray, s0: FloatArray, h_s: FloatArray,
             nu: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Eq. 8-9 for one measurement (Kalman form, so a zero prior works): H_s and the
    innovation ``nu`` were linearised at ``s0``. Returns the new mean, covariance and the
    log-likelihood of the measurement under the prior (the weight with the motion noise)."""
    e = nu - h_s @ np.array([mean[0] - s0[0], mean[1] - s0[1], float(wrap(mean[2] - s0[2]))])
    e[1] = float(wrap(e[1]))
    s = h_s @ cov @ h_s.T + v
    gain = cov @ h_s.T @ np.linalg.inv(s)
    new_mean = mean + gain @ e
    new_mean[2] = float(wrap(new_mean[2]))
    new_cov = cov - gain @ s @ gain.T
    return new_mean, 0.5 * (new_cov + new_cov.T), log_likelihood(e, s)


def proposal_information_form(mean: FloatArray, cov: FloatArray, h_s: FloatArray,
                              nu: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. 8-9 as the paper prints them: ``Sigma = (H^T V^-1 H + Sigma^-1)^-1``,
    ``mu = Sigma H^T V^-1 nu + s_hat`` (needs an invertible prior)."""
    v_inv = np.linalg.inv(v)
    new_cov = np.linalg.inv(h_s.T @ v_inv @ h_s + np.linalg.inv(cov))
    return mean + new_cov @ h_s.T @ v_inv @ nu, new_cov


def cholesky_psd(a: FloatArray) -> FloatArray:
    """Lower Cholesky factor of a positive SEMI-definite matrix (a zero pivot gives a zero
    column)."""
    n = a.shape[0]
    out = np.zeros_like(a)
    for j in range(n):
        d = a[j, j] - out[j, :j] @ out[j, :j]
        out[j, j] = math.sqrt(max(d, 0.0))
        for i in range(j + 1, n):
            v = a[i, j] - out[i, :j] @ out[j, :j]
            out[i, j] = v / out[j, j] if out[j, j] > 0.0 else 0.0
    return out


def ekf_update(mu: FloatArray, sigma: FloatArray, nu: FloatArray, h: FloatArray,
               noise: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. 11-13: ``V = H Sigma H^T + R`` (Eq. 6), ``K = Sigma H^T V^-1`` (Eq. 11),
    ``mu + K nu`` (Eq. 12), ``(I - K H) Sigma`` (Eq. 13, Joseph form)."""
    v = h @ sigma @ h.T + noise
    gain = sigma @ h.T @ np.linalg.inv(v)
    i_kh = np.eye(2) - gain @ h
    new_sigma = i_kh @ sigma @ i_kh.T + gain @ noise @ gain.T
    return mu + gain @ nu, 0.5 * (new_sigma + new_sigma.T)


def init_landmark(pose: FloatArray, z: FloatArray, noise: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
    """The inverse of g: ``mu = p + r (cos phi, sin phi)``, ``Sigma = G R G^T``."""
    phi = pose[2] + z[1]
    c, s = math.cos(phi), math.sin(phi)
    g = np.array([[c, -z[0] * s], [s, z[0] * c]])
    return np.array([pose[0] + z[0] * c, pose[1] + z[0] * s]), g @ noise @ g.T


# -- weights, Eq. 14-16, resampling --------------------------------------------------


def normalise(log_w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Normalised (log weights, weights); uniform if none is usable."""
    n = log_w.shape[0]
    top = np.max(log_w)
    if not math.isfinite(top):
        return np.full(n, -math.log(n)), np.full(n, 1.0 / n)
    w = np.exp(log_w - top)
    return log_w - (top + math.log(w.sum())), w / w.sum()


def ess(w: FloatArray) -> float:
    """Eq. 14-15: ``M / (1 + cv^2)``, ``cv^2 = (1/M) sum (M w_i - 1)^2``, clipped to [1, M]."""
    m = w.shape[0]
    cv2 = np.mean((m * w - 1.0) ** 2)
    return float(min(max(m / (1.0 + cv2), 1.0), m))


def population(ess_value: float, m: int, m_min: int, m_max: int) -> int:
    """Eq. 16: ``P = M_max - ESS (M_max - M_min) / M``, rounded half up and clipped."""
    p = math.floor(m_max - ess_value * (m_max - m_min) / m + 0.5)
    return int(min(max(p, m_min), m_max))


def low_variance_resample(w: FloatArray, n_out: int, u: float) -> IntArray:
    """Systematic resampling with the uniform draw ``u``: the particle whose slice of the
    cumulative weights holds each pointer ``(u + k) / n_out``."""
    cum = np.cumsum(w) / np.sum(w)
    cum[-1] = 1.0
    return np.minimum(np.searchsorted(cum, (u + np.arange(n_out)) / n_out, side="left"),
                      w.shape[0] - 1)


# -- the filters --------------------------------------------------------------------


@dataclass
class Particle:
    pose: FloatArray
    lm: list[FloatArray] = field(default_factory=list)
    lm_cov: list[FloatArray] = field(default_factory=list)
    #: existence log odds of each landmark (+inf: preloaded)
    exist: list[float] = field(default_factory=list)
    log_w: float = 0.0
    score: float = 0.0


FLAGS = {  # samples_motion, refines, samples_refined, assoc_pose_term, gated
    "fastslam1": (True, False, False, False, False),
    "fastslam2": (False, True, True, True, False),
    "ceslam": (False, True, True, True, True),
    "acslam": (True, True, False, False, True),
}


class ReferenceFilter:
    """One of the four filters (``name`` as in :data:`FLAGS`), per particle, in matrix form.

    ``counts`` holds the operations the algorithm needs: ``pair_evaluations`` (pairs on
    which Eq. 4-7 are evaluated: every landmark, or those inside the gate),
    ``particle_steps`` and ``landmark_updates``.
    """

    def __init__(self, name: str, params: SLAMParams, rng: np.random.Generator,
                 initial_pose: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self.name = name
        self.p = params
        self.rng = rng
        (self.samples_motion, self.refines, self.samples_refined, self.assoc_pose_term,
         self.gated) = FLAGS[name]
        if name == "acslam" and params.acslam_association_pose_term:
            self.assoc_pose_term = True
        m = params.n_particles
        if name == "acslam":
            m = int(min(max(m, params.m_min), params.m_max))
        pose = np.asarray(initial_pose, dtype=np.float64)
        self.particles = [Particle(pose.copy(), log_w=-math.log(m)) for _ in range(m)]
        self.slot_of_id: dict[int, int] = {}
        self.ess = float(m)
        self.counts = {"pair_evaluations": 0, "particle_steps": 0, "landmark_updates": 0}
        self.r = params.measurement_noise
        self.var = params.motion_variances

    def preload_map(self, means: ArrayLike, covariances: ArrayLike | None = None) -> None:
        """Every particle gets the same map (as :meth:`SLAMFilter.preload_map`): ``means``
        (K, 2), ``covariances`` (K, 2, 2) (default ``var_range * I``), existence +inf."""
        mu = np.asarray(means, dtype=np.float64)
        cov = (np.tile(np.eye(2) * self.p.var_range, (mu.shape[0], 1, 1))
               if covariances is None else np.asarray(covariances, dtype=np.float64))
        for q in self.particles:
            q.lm = [m.copy() for m in mu]
            q.lm_cov = [c.copy() for c in cov]
            q.exist = [math.inf] * mu.shape[0]

    def best_pose(self) -> FloatArray:
        return self.particles[int(np.argmax([q.score for q in self.particles]))].pose.copy()

    def step(self, odometry: ArrayLike, ranges: ArrayLike = (), bearings: ArrayLike = (),
             ids: ArrayLike | None = None) -> None:
        p = self.p
        odo = np.asarray(odometry, dtype=np.float64)
        z_all = np.column_stack([np.asarray(ranges, float), np.asarray(bearings, float)])
        keep = z_all[:, 0] >= p.min_range
        if p.drop_edge_observations:
            keep &= (z_all[:, 0] <= p.max_range) & (np.abs(z_all[:, 1]) <= 0.5 * p.fov)
        z = z_all[keep]
        known = p.known_correspondence
        id_list = np.asarray(ids, dtype=np.int64)[keep].tolist() if known else []
        n = len(self.particles)
        if p.scaled_motion_noise:  # an odometry motion model: noise grows with the motion
            dist = math.sqrt(odo[0] * odo[0] + odo[1] * odo[1])
            self.var = (p.motion_variances + p.motion_variances_per_m * dist
                        + p.motion_variances_per_rad * abs(odo[2]))
        draw_motion = self.samples_motion and bool((self.var > 0).any()
                                                   or p.scaled_motion_noise)
        eps_motion = self.rng.standard_normal((n, 3)) if draw_motion else None
        eps_pose = self.rng.standard_normal((n, 3)) if self.samples_refined else None
        new_ids = [lid for j, lid in enumerate(id_list) if lid not in self.slot_of_id
                   and lid not in id_list[:j]]
        for i, q in enumerate(self.particles):
            self.counts["particle_steps"] += 1
            u = odo + np.sqrt(self.var) * eps_motion[i] if eps_motion is not None else odo
            q.pose = compose(q.pose, u)
            if known:
                self._known(q, z, id_list, None if eps_pose is None else eps_pose[i])
            else:
                self._unknown(q, z, None if eps_pose is None else eps_pose[i])
        for lid in new_ids:
            self.slot_of_id[lid] = len(self.particles[0].lm) - len(new_ids) + new_ids.index(lid)
        self._resample(z.shape[0] > 0)

    def _unknown(self, q: Particle, z: FloatArray, eps: FloatArray | None) -> None:
        p = self.p
        cov = motion_covariance(q.pose[2], self.var) if self.refines else None
        g_range = max([p.gate_range] + [zj[0] + p.gate_range_margin for zj in z])
        g_fov = min(math.pi, max([p.gate_half_fov]
                                 + [abs(zj[1]) + p.gate_bearing_margin for zj in z]))
        cands, terms = [], []
        if z.shape[0]:
            for k, (mu, sigma) in enumerate(zip(q.lm, q.lm_cov, strict=True)):
                if self.gated and not in_gate(q.pose, mu, g_range, g_fov):
                    continue
                self.counts["pair_evaluations"] += 1
                z_hat = predict_measurement(q.pose, mu)
                h_lm, h_s = jacobians(q.pose, mu)
                v = h_lm @ sigma @ h_lm.T + self.r
                big_l = v + h_s @ cov @ h_s.T if self.assoc_pose_term else v
                cands.append(k)
                terms.append((z_hat, h_s, v, big_l))
        parts = [gaussian(t[3]) for t in terms]
        d2 = np.array([[mahalanobis(innovation(zj, t[0]), g[0])
                        for t, g in zip(terms, parts, strict=True)]
                       for zj in z]).reshape(z.shape[0], len(terms))
        ll = np.array([[g[1] - 0.5 * d2[j, c] for c, g in enumerate(parts)]
                       for j in range(z.shape[0])]).reshape(d2.shape)
        match = associate(ll, d2, p.log_p0, p.association_d2, p.new_landmark_d2)
        inc = 0.0
        mean, s0 = q.pose.copy(), q.pose.copy()
        for j, c in enumerate(match):
            if c < 0:
                inc += p.log_p0
            elif not self.refines:
                inc += ll[j, c]
            else:
                z_hat, h_s, v, _ = terms[c]
                mean, cov, lik = proposal(mean, cov, s0, h_s, innovation(z[j], z_hat), v)
                inc += lik if self.samples_refined else ll[j, c]
        self._finish_pose(q, mean, cov, eps)
        q.log_w += inc
        q.score += inc
        for j, c in enumerate(match):
            if c >= 0:
                self._update(q, cands[c], z[j])
                if p.landmark_existence and q.exist[cands[c]] < p.existence_max:
                    q.exist[cands[c]] = min(q.exist[cands[c]] + p.existence_hit,
                                            p.existence_max)
            elif c == NEW_LANDMARK:
                mu, sigma = init_landmark(q.pose, z[j], self.r)
                q.lm.append(mu)
                q.lm_cov.append(sigma)
                q.exist.append(0.0)
        if p.landmark_existence and z.shape[0]:
            self._existence(q, cands, match, d2)

    def _existence(self, q: Particle, cands: list[int], match: list[int],
                   d2: FloatArray) -> None:
        """Existence log odds: every candidate no observation explains (matched, or a
        rejected observation within ``new_landmark_d2``) that lies inside the sensor's view
        from the final pose loses ``existence_miss``; then every provisional landmark (log
        odds <= 0) among the newest ``DECAY_WINDOW`` loses ``existence_decay``; those
        below ``existence_remove`` are removed,
        the particle's last landmark taking the slot (highest slot first)."""
        p = self.p
        for c, k in enumerate(cands):
            rejected = [j for j, mj in enumerate(match) if mj == REJECTED]
            if c in match or any(d2[j, c] <= p.new_landmark_d2 for j in rejected):
                continue
            z_hat = predict_measurement(q.pose, q.lm[k])
            if z_hat[0] <= p.view_range and abs(z_hat[1]) <= p.view_half_fov:
                q.exist[k] -= p.existence_miss
        newest = range(max(len(q.exist) - DECAY_WINDOW, 0), len(q.exist))
        for k in newest:
            if q.exist[k] <= 0.0 and p.existence_decay > 0.0:
                q.exist[k] -= p.existence_decay
        doomed = [k for k in range(len(q.exist)) if q.exist[k] < p.existence_remove]
        for k in sorted(doomed, reverse=True):
            for lst in (q.lm, q.lm_cov, q.exist):
                lst[k] = lst[-1]
                lst.pop()

    def _known(self, q: Particle, z: FloatArray, id_list: list[int],
               eps: FloatArray | None) -> None:
        p = self.p
        cov = motion_covariance(q.pose[2], self.var) if self.refines else None
        mean = q.pose.copy()
        inc = 0.0
        rejected: set[int] = set()
        for j, lid in enumerate(id_list):
            if lid not in self.slot_of_id:
                inc += p.log_p0
                continue
            k = self.slot_of_id[lid]
            self.counts["pair_evaluations"] += 1
            mu, sigma = q.lm[k], q.lm_cov[k]
            h_lm, h_s = jacobians(mean, mu)
            v = h_lm @ sigma @ h_lm.T + self.r
            nu = innovation(z[j], predict_measurement(mean, mu))
            big_l = v + h_s @ cov @ h_s.T if self.refines else v
            if mahalanobis(nu, gaussian(big_l)[0]) > p.known_gate_d2:
                rejected.add(j)  # the chi-square gate: an outlier
                inc += p.log_p0
                continue
            if self.refines:
                mean, cov, lik = proposal(mean, cov, mean.copy(), h_s, nu, v)
                inc += lik
            else:
                inc += log_likelihood(nu, v)
        self._finish_pose(q, mean, cov, eps)
        q.log_w += inc
        q.score += inc
        created: dict[int, int] = {}
        for j, lid in enumerate(id_list):
            if j in rejected:
                continue
            k = self.slot_of_id.get(lid, created.get(lid))
            if k is None:
                mu, sigma = init_landmark(q.pose, z[j], self.r)
                created[lid] = len(q.lm)
                q.lm.append(mu)
                q.lm_cov.append(sigma)
                q.exist.append(0.0)
            else:
                self._update(q, k, z[j])

    def _finish_pose(self, q: Particle, mean: FloatArray, cov: FloatArray | None,
                     eps: FloatArray | None) -> None:
        if not self.refines:
            return
        if self.samples_refined:
            q.pose = mean + cholesky_psd(cov) @ eps
            q.pose[2] = float(wrap(q.pose[2]))
        else:
            q.pose = mean

    def _update(self, q: Particle, k: int, z: FloatArray) -> None:
        self.counts["landmark_updates"] += 1
        h_lm, _ = jacobians(q.pose, q.lm[k])
        nu = innovation(z, predict_measurement(q.pose, q.lm[k]))
        q.lm[k], q.lm_cov[k] = ekf_update(q.lm[k], q.lm_cov[k], nu, h_lm, self.r)

    @staticmethod
    def _copy(q: Particle) -> Particle:
        """A particle with its own copy of the map (no sharing between particles)."""
        return Particle(q.pose.copy(), [m.copy() for m in q.lm], [c.copy() for c in q.lm_cov],
                        list(q.exist), q.log_w, q.score)

    def _resample(self, had_observations: bool) -> None:
        p = self.p
        log_w, w = normalise(np.array([q.log_w for q in self.particles]))
        self.ess = ess(w)
        if not had_observations:
            return
        m = len(self.particles)
        if self.name == "acslam":
            n_next = population(self.ess, m, p.m_min, p.m_max)
        elif p.resample_ess_ratio >= 1.0 or self.ess < p.resample_ess_ratio * m:
            n_next = m
        else:
            for q, lw in zip(self.particles, log_w, strict=True):
                q.log_w = float(lw)
            return
        idx = low_variance_resample(w, n_next, self.rng.random())
        self.particles = [self._copy(self.particles[i]) for i in idx]
        for q, i in zip(self.particles, idx, strict=True):
            q.log_w = -math.log(n_next)
            q.score = float(log_w[i])
