"""Batch least-squares SLAM over a whole log: a reference estimator beside the four filters.

The filters estimate online with a few dozen particles. This module computes the maximum a
posteriori path and map of a :class:`~acslam_gym.slam.log.SLAMLog` under the same models:
the odometry motion model of :class:`~acslam_gym.slam.params.SLAMParams` (Eq. 3, variances
per metre and per radian summed along the path and propagated to pose nodes), the
range-bearing measurement model (Eq. 4) with noise R, and the log's initial pose as a tight
prior, plus a run-wide odometry calibration the filters do not have (below). It is what a
graph-SLAM back end would give on the same data, and it answers "how well do the data allow
at all", which separates the limits of the data from those of a particle filter
(docs/results.md, "Recorded logs of the MRCLAM kind").

How it works (Thrun, Burgard and Fox, *Probabilistic Robotics*, ch. 11 "GraphSLAM"):

* **Nodes.** A pose node every ``node_every`` steps and after every step with observations;
  the odometry between two nodes is one relative-pose factor with its propagated covariance.
* **Incremental solve.** The log is taken in order. After a step with matched observations,
  at most every ``solve_every_s`` seconds, the newest ``window_s`` seconds of nodes and every
  landmark are re-estimated by Gauss-Newton (older nodes held), and every ``full_every_s``
  seconds all of them; at the end all of them again until converged. Outliers are
  down-weighted by iteratively reweighted least squares with a truncated quadratic: a
  measurement whose squared Mahalanobis distance exceeds ``outlier_d2`` (chi-square, 2 dof,
  99.9 %) counts as ``outlier_d2`` however far it is.
* **Odometry calibration.** Two run-wide scale errors, on the distance and on the turn of
  every odometry increment (prior sd ``SCALE_SD``), are estimated with the path in the
  solves over all nodes: a wheel radius or track width a few per cent off turns the whole
  map otherwise (the simulated MRCLAM-like robots' turn rates are off by 4 % sd).
* **Turn-rate error** (with ``params.turn_rate_noise_sd > 0``; off in every preset). The
  odometry's heading error is correlated in time: over a second it is a turn-rate error,
  over a minute a random walk. Each node carries that error ``beta`` (rad/s), a first-order
  Gauss-Markov process (``beta_{k+1} = a beta_k + w``, ``a = exp(-gap / tau)``, ``w`` of
  variance ``sd^2 (1 - a^2)``, ``beta_0`` of variance ``sd^2``) estimated with the path;
  an odometry factor's relative pose takes ``beta`` times its time in motion as extra turn
  (:func:`turn_rate_jacobian`), and its heading variance keeps only the per-step part.
  A white model fitted over 10 s, as the filters need, is twice too wide over the second
  between two measurements (median heading sd 3.2 degrees over 1 s in motion, where ten
  simulated logs' ground truth shows 1.6 and the process at 0.03 rad/s and 2 s gives 1.6);
  the process is as tight as the data over a second and as wide over a minute. With ids it
  fits the simulated recordings better; with the smoother's own association it changes the
  outcome of a fifth of them for no net gain (docs/results.md, "A turn-rate error in the
  smoother: tried and left off"). Without it the nodes' ``beta`` are left out of every
  solve.
* **Association** (without known correspondence). An observation is gated by its Mahalanobis
  distance to every landmark under the joint covariance of the pose and the landmark (from
  the window's information matrix, the pose propagated by the odometry since). A pair is a
  candidate when it is inside the gate and its likelihood exceeds that of a landmark
  anywhere in the view (``1 / (max_range fov)``, the ML association's new-landmark density:
  a far post under an uncertain heading spreads its likelihood thin). The observations of
  one step are assigned jointly among their candidates (a small assignment problem, no two
  to one landmark), and a match is kept only when no other landmark fits within
  ``AMBIGUITY_MARGIN`` of it. An observation without a candidate makes a new landmark at
  once (a duplicate is cheap to undo, a wrong match is not); one with candidates but no
  match is left out as ambiguous. A solve that took in new matches is undone and repeated
  without them when afterwards a new match lies outside its gate or more of the earlier
  measurements do than before (a joint-compatibility check after the fact: a wrong match is
  absorbed by turning the map, which pushes others out). After every solve over all nodes,
  two landmarks within ``MERGE_DISTANCE`` whose difference is inside the gate under their
  joint covariance and that no step observed together are merged. Once the whole log is
  solved, twice: duplicates are merged, every observation is associated again against the
  solved map, and the whole is solved again. Landmarks with fewer than
  ``min_observations`` observations are left out of the reported map.
* **Two association hypotheses** (without known correspondence). Which post an
  observation is taken for decides the map, and a wrong match after a long stretch on
  odometry alone turns the rest of it. The association is run twice, under ``params``'
  motion model and under the other one (:func:`alternative_motion_model`: the turn-rate
  process :data:`HYPOTHESIS_TURN_RATE` when ``params`` have none, the white model when they
  have one); the second solution is solved again under ``params``' model, and the one with
  the lower score is kept. The score is -2 log of the hypothesis' posterior: the
  robust cost plus :func:`landmark_penalty` per landmark and per observation left out (a
  landmark's first observation is explained by the new-landmark density, every other one
  by the measurement model). A duplicate lowers the cost but pays a landmark; a wrong match
  pays in the cost of every measurement it strains (docs/results.md, "Two association
  hypotheses, the likelier kept").
* **Missed loop closures** (without known correspondence). After a long stretch on
  odometry alone the robot can come back to posts it mapped before with its heading some
  degrees off, and map them a second time in the turned frame: a part of the map mapped
  twice, which no gate on single landmarks catches (the copies lie metres apart). The kept
  solution is searched for rigid copies (:func:`_rigid_copies`: later landmarks that one
  rigid transform brings within ``LOOP_TOLERANCE`` of earlier ones no step saw them
  with, at least three pairs, found by trying the transform of every two pairs whose
  distances agree and refined by least squares over its pairs). For each of up to three
  distinct copies, the path after the stretch where the frame turned and the landmarks
  first seen after it are moved by the transform, the turn spread over that stretch as the
  odometry's heading variance grows (:func:`_apply_copy`; of the stretches :func:`_ramps`
  names, the one cheapest under the robust cost), the copies are merged into their
  originals, and the whole is solved, merged, associated again and solved. A closure is
  kept when it lowers the score; up to three in turn (docs/results.md, "Missed loop
  closures: a map mapped twice").
* **Several robots** (:func:`smooth_logs`). A recording of the MRCLAM kind holds several
  robots in one arena, each starting at a known pose, and one robot's map is fixed in the
  world only by its initial pose and the odometry up to its first sightings: a heading
  error picked up in those seconds turns the whole map and path, and nothing in its own
  log can undo it. Each log is smoothed alone, then all of them at once over one map
  (:class:`_JointGraph`: every robot's nodes, priors, odometry and scale errors, and
  nothing between two robots but the landmarks they both observe). With known
  correspondence the landmarks are shared by id; with the smoother's own association the
  robots' landmarks are merged where they are one under the joint covariance, every
  observation is associated again and the whole solved, twice. A robot's frame error is
  then pulled toward the others' (docs/results.md, "Several robots: one map for the
  recording"). A merge ties only what lies within ``MERGE_DISTANCE``, and a map turned by
  15 deg puts a post 5 m away 1.3 m off, so before that the robots' maps alone are
  compared (:func:`frame_alignments`): a robot whose map one rigid transform brings onto
  the others' with many more landmarks paired than in place (``FRAME_GAIN``,
  ``FRAME_MIN_GAIN``; the others' landmarks taken one per post, the transform found as
  the rigid copies below are) is turned onto them, path and map, one robot at a time, the
  one that gains most first. Its landmarks the transform paired start merged into the
  others', and the joint solve starting from there is kept when it scores lower
  (:func:`_association_score` over all robots) than the one without the turn
  (docs/results.md, "Several robots: a turned map turned back").

Everything here is numpy / scipy sparse linear algebra over the whole problem (batch work);
a 600 s MRCLAM-like log takes 5-10 s with known correspondence, about 45 s with two
association hypotheses and about 105 s with the loop closures after them, where a filter
takes well under a second a log; the joint solve of five robots adds about 4 s a log with
known correspondence and 17-22 s a log with the smoother's own association (the search for
turned maps included; docs/results.md, "Several robots: a turned map turned back").
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.sparse as sps
from numba import njit
from scipy.optimize import linear_sum_assignment
from scipy.sparse.linalg import splu

from acslam_gym.angles import wrap_angle

from .log import SLAMLog
from .params import SLAMParams
from .types import BoolArray, FloatArray, IntArray

_LOG = logging.getLogger(__name__)

#: The match gate on the squared Mahalanobis distance (chi-square, 2 dof, 99.9 %).
MATCH_D2 = 13.82
#: The prior sd of the odometry's scale errors on distance and turn (a run-wide
#: calibration the smoother estimates: wheel radii and track width are never exact).
SCALE_SD = 0.1
_PRIOR_WEIGHT = 1e3  # whitening of the initial-pose prior (sd 1 mm / 1 mrad)
#: Added to every odometry factor's covariance (m^2, rad^2): a robot standing still gets a
#: 1 mm / 1 mrad factor instead of an exact one, which keeps the normal equations well
#: conditioned (the measurements' information is 1e2-1e4).
_COV_FLOOR = 1e-6
#: A match is left out as ambiguous when another landmark's squared Mahalanobis distance is
#: within this of the match's.
AMBIGUITY_MARGIN = 4.0
#: Landmarks closer than this (m) are candidates for a merge (:func:`_merge_duplicates`).
MERGE_DISTANCE = 1.0
#: The variance (m^2) a new landmark has in the association's covariance until it is solved.
_NEW_LANDMARK_VAR = 0.25
#: The turn-rate process (sd rad/s, time constant s) of the second association hypothesis
#: when the params have none: what :func:`acslam_gym.slam.noise.turn_rate_noise_fit`
#: measures on the simulated MRCLAM-like recordings (docs/results.md, "Two association
#: hypotheses, the likelier kept").
HYPOTHESIS_TURN_RATE = (0.03, 2.0)
#: Distance (m) within which a landmark and its copy must agree under one rigid transform
#: for a missed loop closure (:func:`_rigid_copies`).
LOOP_TOLERANCE = 0.5
#: A robot's map alone is turned onto the other robots' (:func:`frame_alignments`) when a
#: rigid transform pairs at least ``FRAME_GAIN`` times as many of its landmarks with theirs
#: as lie near theirs in place, and at least ``FRAME_MIN_GAIN`` more.
FRAME_GAIN = 1.5
FRAME_MIN_GAIN = 4
_NS = 4  # variables per node: x, y, heading and the odometry's turn-rate error


@dataclass(frozen=True)
class SmootherResult:
    """The smoothed path at every pose of the log, the map and what the solve did."""

    times: FloatArray  # (T + 1,)
    poses: FloatArray  # (T + 1, 3)
    landmarks: FloatArray  # (K, 2): landmarks with at least min_observations observations
    landmark_ids: IntArray  # (K,): the log's ids (known correspondence) or 0..K-1
    association: IntArray  # (N,): landmark row of each observation, -1 when left out
    odometry_scale: FloatArray  # (2,): the estimated factors on distance and turn
    node_times: FloatArray  # (n_nodes,)
    turn_rate_error: FloatArray  # (n_nodes,): the odometry's turn-rate error (rad/s), or 0
    n_nodes: int
    iterations: int  # Gauss-Newton iterations over the whole run (every hypothesis)
    runtime_s: float
    #: (H,): the score (module docstring; lower is likelier) of each association
    #: hypothesis run, params' own motion model first; empty with known correspondence
    hypothesis_scores: FloatArray
    hypothesis: int  # the kept one (0: params' own motion model)
    #: missed loop closures made after the hypotheses (module docstring), each lowering
    #: the score; 0 with known correspondence
    loop_closures: int = 0
    #: the score of the returned solution (nan with known correspondence)
    score: float = math.nan
    #: (3,): the rigid transform (angle rad, x m, y m) the joint solve turned this robot's
    #: path and map by before it started (:func:`frame_alignments`); (0,) where it was
    #: not turned, in every result alone and with known correspondence
    frame_turn: FloatArray = field(default_factory=lambda: np.zeros(0))


def _compose(a: FloatArray, d: FloatArray) -> FloatArray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * d[0] - s * d[1], a[1] + s * d[0] + c * d[1],
                     wrap_angle(a[2] + d[2])])


def odometry_factor(increments: FloatArray, params: SLAMParams) -> tuple[FloatArray, FloatArray]:
    """The relative pose (3,) of a run of odometry increments (Eq. 3 without noise) and its
    covariance (3, 3) in the starting frame: each increment's variances (per step, per metre,
    per radian, kernels.motion_variances_eq3) propagated to first order, plus a floor of
    ``1e-6`` (m^2, rad^2). With a turn-rate error process
    (``params.turn_rate_noise_sd > 0``) the heading keeps only its per-step variance: the
    process carries the heading error that the per-metre and per-radian terms stand in for
    in a white model."""
    rel = np.zeros(3)
    cov = np.zeros((3, 3))
    p = params
    white_heading = p.turn_rate_noise_sd == 0.0
    for d in increments:
        dist = math.hypot(d[0], d[1])
        var_dtheta = p.var_dtheta
        if white_heading:
            var_dtheta += p.var_dtheta_per_m * dist + p.var_dtheta_per_rad * abs(d[2])
        q = np.diag([p.var_dx + p.var_dx_per_m * dist, p.var_dy + p.var_dy_per_m * dist,
                     var_dtheta])
        c, s = math.cos(rel[2]), math.sin(rel[2])
        j_pose = np.array([[1.0, 0.0, -s * d[0] - c * d[1]], [0.0, 1.0, c * d[0] - s * d[1]],
                           [0.0, 0.0, 1.0]])
        j_inc = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        cov = j_pose @ cov @ j_pose.T + j_inc @ q @ j_inc.T
        rel = _compose(rel, d)
    return rel, cov + _COV_FLOOR * np.eye(3)


def scale_jacobian(increments: FloatArray) -> FloatArray:
    """(3, 2): how the relative pose of a run of increments changes with odometry scale
    factors ``(1 + s_v, 1 + s_omega)`` on the distance and the turn of every increment, at
    ``s = 0`` (d/ds_v: the path's displacement; d/ds_omega: each increment's displacement
    turned by the heading turned before it, and the total turn)."""
    out = np.zeros((3, 2))
    th = 0.0
    for d in increments:
        c, s = math.cos(th), math.sin(th)
        wx, wy = c * d[0] - s * d[1], s * d[0] + c * d[1]  # the increment in the run's frame
        out[0, 0] += wx
        out[1, 0] += wy
        out[0, 1] += -th * wy
        out[1, 1] += th * wx
        th += d[2]
    out[2, 1] = th
    return out


def turn_rate_jacobian(increments: FloatArray, dt: float) -> FloatArray:
    """(3,): how the relative pose of a run of increments of ``dt`` seconds changes with a
    turn-rate error ``beta`` (rad/s) added to every increment in motion, at ``beta = 0``
    (each increment's displacement turned by the heading the error added before it; the
    total turn ``beta`` times the time in motion). A robot standing still does not turn."""
    out = np.zeros(3)
    th = 0.0
    tb = 0.0  # the turn the error has added before this increment, per unit beta
    for d in increments:
        c, s = math.cos(th), math.sin(th)
        wx, wy = c * d[0] - s * d[1], s * d[0] + c * d[1]
        out[0] += -tb * wy
        out[1] += tb * wx
        th += d[2]
        if d[0] != 0.0 or d[1] != 0.0 or d[2] != 0.0:
            tb += dt
    out[2] = tb
    return out


class _Graph:
    """The factor graph: pose nodes, odometry factors, measurement factors, landmarks."""

    def __init__(self, log: SLAMLog, params: SLAMParams, node_every: int) -> None:
        t = log.n_steps
        nodes = np.union1d(np.arange(0, t + 1, node_every), np.unique(log.obs_step) + 1)
        self.nodes = nodes[nodes <= t]
        self.n = int(self.nodes.size)
        # the turn-rate error: a first-order Gauss-Markov process over the nodes, or none
        sd, tau = params.turn_rate_noise_sd, params.turn_rate_noise_time_constant_s
        rels, covs, jac_scale, jac_bias = [], [], [], []
        for a, b in zip(self.nodes[:-1], self.nodes[1:], strict=True):
            rel, cov = odometry_factor(log.odometry[a:b], params)
            rels.append(rel)
            covs.append(cov)
            jac_scale.append(scale_jacobian(log.odometry[a:b]))
            if sd > 0.0:
                jac_bias.append(turn_rate_jacobian(log.odometry[a:b], log.dt))
        gaps = np.diff(self.nodes) * log.dt
        if sd > 0.0:
            self.jac_bias = np.array(jac_bias).reshape(-1, 3)
            self.bias_a = np.exp(-gaps / tau)
            self.bias_q = sd * sd * (1.0 - self.bias_a**2)  # the process noise per factor
            self.bias_sqrt_info = 1.0 / np.sqrt(self.bias_q)
            self.bias_prior = 1.0 / sd
        else:  # no such variables: zero rows leave their columns out of every solve
            self.jac_bias = np.zeros((gaps.size, 3))
            self.bias_a = np.zeros(gaps.size)
            self.bias_q = np.zeros(gaps.size)
            self.bias_sqrt_info = np.zeros(gaps.size)
            self.bias_prior = 0.0
        self.rels = np.array(rels).reshape(-1, 3)
        self.covs = np.array(covs).reshape(-1, 3, 3)  # in each factor's starting frame
        self.covs_sqrt_info = np.linalg.cholesky(np.linalg.inv(self.covs)).transpose(0, 2, 1)
        self.jac_scale = np.array(jac_scale).reshape(-1, 3, 2)
        self.obs_node = np.searchsorted(self.nodes, log.obs_step + 1)
        self.obs_r = np.asarray(log.obs_range, dtype=np.float64)
        self.obs_b = np.asarray(log.obs_bearing, dtype=np.float64)
        self.sr = math.sqrt(params.var_range)
        self.sb = math.sqrt(params.var_bearing)
        self.x0 = log.initial_pose()
        self.n_scale = 2  # the run-wide scale errors on distance and turn

    def rel(self, k: int, scale: FloatArray, bias: float = 0.0) -> FloatArray:
        """The relative pose of odometry factor ``k`` under the scale errors ``scale``."""
        return self.rels[k] + self.jac_scale[k] @ scale + self.jac_bias[k] * bias

    def residuals(self, poses: FloatArray, bias: FloatArray, scale: FloatArray,
                  lms: FloatArray, assoc: IntArray,
                  w: FloatArray, first: int, last: int, jacobian: bool = True
                  ) -> tuple[FloatArray, sps.csr_matrix | None, IntArray, FloatArray]:
        """Whitened residuals of the priors (initial pose and its turn-rate error, odometry
        scale), the odometry factors and the turn-rate error's Gauss-Markov steps between
        nodes ``first`` .. ``last - 1`` and the measurements on nodes below ``last``
        (weights ``w``), their sparse Jacobian over every variable (each node's pose and
        turn-rate error ``bias``, the two scale errors, landmarks), the rows of the
        measurements used and their unweighted squared Mahalanobis distances."""
        n_var = _NS * self.n + 2 + 2 * lms.shape[0]
        sc = _NS * self.n  # the scale errors' columns
        res, rows, cols, vals = [], [], [], []
        e0 = poses[0] - self.x0
        e0[2] = wrap_angle(e0[2])
        res.append(_PRIOR_WEIGHT * e0)
        res.append(np.array([bias[0] * self.bias_prior]))
        res.append(scale / SCALE_SD)
        rows.append(np.arange(6))
        cols.append(np.r_[0:4, sc:sc + 2])
        vals.append(np.r_[np.full(3, _PRIOR_WEIGHT), self.bias_prior, np.full(2, 1.0 / SCALE_SD)])
        r0 = 6
        k = np.arange(max(first, 1) - 1, last - 1)
        a, b = poses[k], poses[k + 1]
        c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
        dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
        rel = self.rels[k] + self.jac_scale[k] @ scale + self.jac_bias[k] * bias[k][:, None]
        e = np.column_stack([c * dx + s * dy - rel[:, 0], -s * dx + c * dy - rel[:, 1],
                             wrap_angle(b[:, 2] - a[:, 2] - rel[:, 2])])
        li = self.covs_sqrt_info[k]
        res.append(np.einsum("kij,kj->ki", li, e).ravel())
        if jacobian:
            ja = np.zeros((k.size, 3, 3))
            ja[:, 0, 0], ja[:, 0, 1], ja[:, 0, 2] = -c, -s, -s * dx + c * dy
            ja[:, 1, 0], ja[:, 1, 1], ja[:, 1, 2] = s, -c, -c * dx - s * dy
            ja[:, 2, 2] = -1.0
            jb = np.zeros((k.size, 3, 3))
            jb[:, 0, 0], jb[:, 0, 1], jb[:, 1, 0], jb[:, 1, 1], jb[:, 2, 2] = c, s, -s, c, 1.0
            rr = np.broadcast_to(r0 + 3 * np.arange(k.size)[:, None, None]
                                 + np.arange(3)[None, :, None], ja.shape)
            cc = np.broadcast_to(_NS * k[:, None, None] + np.arange(3)[None, None, :], ja.shape)
            for block, off in ((ja, 0), (jb, _NS)):
                rows.append(rr.ravel())
                cols.append((cc + off).ravel())
                vals.append(np.einsum("kij,kjl->kil", li, block).ravel())
            js = -np.einsum("kij,kjl->kil", li, self.jac_scale[k])
            rows.append(np.broadcast_to(rr[:, :, :1], js.shape).ravel())
            cols.append(np.broadcast_to(sc + np.arange(2)[None, None, :], js.shape).ravel())
            vals.append(js.ravel())
            jbias = -np.einsum("kij,kj->ki", li, self.jac_bias[k])
            rows.append(rr[:, :, 0].ravel())
            cols.append(np.repeat(_NS * k + 3, 3))
            vals.append(jbias.ravel())
        r1 = r0 + 3 * k.size
        # the turn-rate error's Gauss-Markov chain
        qb = self.bias_sqrt_info[k]
        res.append(qb * (bias[k + 1] - self.bias_a[k] * bias[k]))
        if jacobian:
            rows.append(np.repeat(r1 + np.arange(k.size), 2))
            cols.append(np.column_stack([_NS * k + 3, _NS * (k + 1) + 3]).ravel())
            vals.append(np.column_stack([-qb * self.bias_a[k], qb]).ravel())
        r1 += k.size
        sel = np.flatnonzero((self.obs_node < last) & (assoc >= 0))
        q = poses[self.obs_node[sel]]
        lm = lms[assoc[sel]]
        ddx, ddy = lm[:, 0] - q[:, 0], lm[:, 1] - q[:, 1]
        d2 = np.maximum(ddx * ddx + ddy * ddy, 1e-12)
        dist = np.sqrt(d2)
        er = (dist - self.obs_r[sel]) / self.sr
        eb = wrap_angle(np.arctan2(ddy, ddx) - q[:, 2] - self.obs_b[sel]) / self.sb
        sw = np.sqrt(w[sel])
        res.append(np.column_stack([er * sw, eb * sw]).ravel())
        jac = None
        if jacobian:
            j = np.arange(sel.size)
            pc = _NS * self.obs_node[sel]
            lc = sc + 2 + 2 * assoc[sel]
            idx = np.column_stack([pc, pc + 1, pc + 2, lc, lc + 1]).ravel()
            zero = np.zeros_like(dist)
            d_r = np.column_stack([-ddx / dist, -ddy / dist, zero, ddx / dist, ddy / dist])
            d_b = np.column_stack([ddy / d2, -ddx / d2, zero - 1.0, -ddy / d2, ddx / d2])
            for off, d, scale in ((0, d_r, self.sr), (1, d_b, self.sb)):
                rows.append(np.repeat(r1 + 2 * j + off, 5))
                cols.append(idx)
                vals.append((d * (sw / scale)[:, None]).ravel())
            n_res = r1 + 2 * sel.size
            jac = sps.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                        np.concatenate(cols))),
                                 shape=(n_res, n_var))
        return np.concatenate(res), jac, sel, er * er + eb * eb


class _JointGraph:
    """The graphs of several robots' logs of one recording as one factor graph over one
    map: every robot's nodes in turn, then every robot's two scale errors, then the
    landmarks. The robots share nothing but the
    landmarks; each keeps its own initial-pose prior, odometry and calibration."""

    def __init__(self, graphs: Sequence[_Graph]) -> None:
        self.graphs = list(graphs)
        self.node_start = np.cumsum([0] + [g.n for g in self.graphs])
        self.obs_start = np.cumsum([0] + [g.obs_r.size for g in self.graphs])
        self.n = int(self.node_start[-1])
        self.n_scale = 2 * len(self.graphs)
        # every robot's observations in turn, on the joint nodes
        self.obs_node = np.concatenate([g.obs_node + a for g, a in
                                        zip(self.graphs, self.node_start, strict=False)])
        self.obs_r = np.concatenate([g.obs_r for g in self.graphs])
        self.obs_b = np.concatenate([g.obs_b for g in self.graphs])

    def residuals(self, poses: FloatArray, bias: FloatArray, scale: FloatArray,
                  lms: FloatArray, assoc: IntArray, w: FloatArray, first: int, last: int,
                  jacobian: bool = True
                  ) -> tuple[FloatArray, sps.csr_matrix | None, IntArray, FloatArray]:
        """:meth:`_Graph.residuals` of every robot over all its nodes (``first`` <= 1 and
        ``last`` = ``n``: the joint solve is over everything), stacked, the Jacobian's
        columns moved to the joint layout."""
        if first > 1 or last != self.n:
            raise ValueError(f"a joint solve is over all {self.n} nodes, got {first}..{last}")
        n_var = _NS * self.n + self.n_scale + 2 * lms.shape[0]
        res, jacs, sels, d2s = [], [], [], []
        for i, g in enumerate(self.graphs):
            a, b = self.node_start[i], self.node_start[i + 1]
            oa, ob = self.obs_start[i], self.obs_start[i + 1]
            r, jac, sel, d2 = g.residuals(poses[a:b], bias[a:b], scale[2 * i:2 * i + 2], lms,
                                          assoc[oa:ob], w[oa:ob], 1, g.n, jacobian)
            res.append(r)
            sels.append(sel + oa)
            d2s.append(d2)
            if jac is not None:
                coo = jac.tocoo()
                own = _NS * g.n  # the robot's own node columns, then its scale, then landmarks
                col = np.where(coo.col < own, _NS * a + coo.col,
                               np.where(coo.col < own + g.n_scale,
                                        _NS * self.n + g.n_scale * i + coo.col - own,
                                        _NS * self.n + self.n_scale + coo.col - own - g.n_scale))
                jacs.append(sps.csr_matrix((coo.data, (coo.row, col)),
                                           shape=(coo.shape[0], n_var)))
        joint = sps.vstack(jacs).tocsr() if jacobian else None
        return np.concatenate(res), joint, np.concatenate(sels), np.concatenate(d2s)


@dataclass
class _State:
    poses: FloatArray
    bias: FloatArray  # (n,): the turn-rate error at each node (rad/s)
    scale: FloatArray  # (2,): the odometry's scale errors on distance and turn
    lms: FloatArray
    assoc: IntArray
    w: FloatArray
    iterations: int = 0


def _robust_weights(d2: FloatArray, gate_d2: float) -> FloatArray:
    """IRLS weights of measurements with squared Mahalanobis distances ``d2``: 1 inside
    the gate, ``gate_d2 / d2`` outside, so an outlier's weighted square stays at
    ``gate_d2`` (a truncated quadratic; inliers keep their full weight, which keeps the
    iteration quadratic near the solution)."""
    return np.where(d2 <= gate_d2, 1.0, gate_d2 / np.maximum(d2, 1e-300))


def _active_columns(graph: _Graph | _JointGraph, first: int, last: int, n_lm: int) -> IntArray:
    """Nodes ``first .. last - 1``, the scale errors when every node is active (a window's
    few seconds calibrate the odometry poorly), then every landmark."""
    nodes = np.arange(_NS * first, _NS * last)
    scale = _NS * graph.n + np.arange(graph.n_scale if first <= 1 else 0)
    return np.concatenate([nodes, scale, _NS * graph.n + graph.n_scale + np.arange(2 * n_lm)])


def _gauss_newton(graph: _Graph | _JointGraph, st: _State, first: int, last: int, max_iter: int,
                  gate_d2: float, tol: float = 1e-4) -> sps.csc_matrix:
    """Levenberg-damped Gauss-Newton on nodes ``first .. last - 1``, the scale errors and
    every landmark, the measurement weights (:func:`_robust_weights`) refreshed after each
    step; the information matrix of the active variables at the end."""
    lam = 1e-6
    cols = _active_columns(graph, first, last, st.lms.shape[0])
    hess = None
    for _ in range(max_iter):
        st.iterations += 1
        res, jac, sel, d2 = graph.residuals(st.poses, st.bias, st.scale, st.lms, st.assoc,
                                            st.w, first, last)
        ja = jac[:, cols]
        hess = (ja.T @ ja).tocsc()
        grad = ja.T @ res
        diag = hess.diagonal()
        free = diag > 0.0
        h = hess[free][:, free] + sps.diags(lam * np.maximum(diag[free], 1e-9))
        step = np.zeros(cols.size)
        step[free] = -splu(h.tocsc()).solve(grad[free])
        new_poses, new_lms, new_bias = st.poses.copy(), st.lms.copy(), st.bias.copy()
        m = _NS * (last - first)
        n_scale = cols.size - m - 2 * st.lms.shape[0]
        node_step = step[:m].reshape(-1, _NS)
        new_poses[first:last] += node_step[:, :3]
        new_bias[first:last] += node_step[:, 3]
        new_poses[first:last, 2] = wrap_angle(new_poses[first:last, 2])
        new_scale = st.scale + step[m:m + n_scale] if n_scale else st.scale
        new_lms += step[m + n_scale:].reshape(-1, 2)
        res2, *_ = graph.residuals(new_poses, new_bias, new_scale, new_lms, st.assoc, st.w,
                                   first, last, jacobian=False)
        old, new = float(res @ res), float(res2 @ res2)
        _LOG.debug("GN %d..%d: cost %.6g -> %.6g, lambda %.1e", first, last, old, new, lam)
        if new <= old:
            st.poses, st.bias, st.scale, st.lms = new_poses, new_bias, new_scale, new_lms
            lam = max(lam * 0.1, 1e-9)
            # IRLS: the weights of the new estimate for the next iteration
            _, _, sel, d2 = graph.residuals(st.poses, st.bias, st.scale, st.lms, st.assoc,
                                            st.w, first, last, jacobian=False)
            w_old = st.w[sel].copy()
            st.w[sel] = _robust_weights(d2, gate_d2)
            if (old - new <= tol * old and np.abs(st.w[sel] - w_old).max(initial=0.0) < 1e-3):
                break
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return hess


def _covariances(hess: sps.csc_matrix, graph: _Graph | _JointGraph, first: int, last: int,
                 n_lm: int) -> tuple[FloatArray, FloatArray]:
    """Joint covariance of the newest node and every landmark from the window's information
    matrix: pose (3, 3) block and the full (3 + 2L, 3 + 2L) matrix."""
    n_scale = hess.shape[0] - _NS * (last - first) - 2 * n_lm
    want = np.concatenate([_NS * (last - 1 - first) + np.arange(_NS),
                           _NS * (last - first) + n_scale + np.arange(2 * n_lm)])
    diag = hess.diagonal()
    free = diag > 0.0
    h = hess[free][:, free] + sps.diags(1e-12 * np.ones(int(free.sum())))
    pos = np.cumsum(free) - 1
    rhs = np.zeros((h.shape[0], want.size))
    ok = free[want]
    rhs[pos[want[ok]], np.flatnonzero(ok)] = 1.0
    sol = splu(h.tocsc()).solve(rhs)
    full = np.full((want.size, want.size), 0.0)
    full[np.ix_(ok, ok)] = sol[pos[want[ok]]][:, ok]
    full[~ok, ~ok] = 1e6
    return full[:_NS, :_NS], full


def _associate_step(graph: _Graph, st: _State, rows: IntArray, pose: FloatArray,
                    joint: FloatArray, params: SLAMParams) -> None:
    """Gate and jointly assign the observations ``rows`` of one step (module docstring)."""
    n_lm = st.lms.shape[0]
    r_cov = np.diag([params.var_range, params.var_bearing])
    d2 = np.full((rows.size, n_lm), np.inf)
    log_norm = np.zeros(n_lm)
    if n_lm:
        dx, dy = st.lms[:, 0] - pose[0], st.lms[:, 1] - pose[1]
        q = np.maximum(dx * dx + dy * dy, 1e-12)
        dist = np.sqrt(q)
        z_hat = np.column_stack([dist, wrap_angle(np.arctan2(dy, dx) - pose[2])])
        for li in range(n_lm):
            hx = np.array([[-dx[li] / dist[li], -dy[li] / dist[li], 0.0],
                           [dy[li] / q[li], -dx[li] / q[li], -1.0]])
            hl = -hx[:, :2]
            h = np.hstack([hx, hl])
            sl = np.r_[0:3, _NS + 2 * li: _NS + 2 + 2 * li]
            s = h @ joint[np.ix_(sl, sl)] @ h.T + r_cov
            s_inv = np.linalg.inv(s)
            log_norm[li] = -math.log(2.0 * math.pi) - 0.5 * math.log(np.linalg.det(s))
            for oi, row in enumerate(rows):
                v = np.array([graph.obs_r[row] - z_hat[li, 0],
                              wrap_angle(graph.obs_b[row] - z_hat[li, 1])])
                d2[oi, li] = v @ s_inv @ v
    matched = np.zeros(rows.size, dtype=bool)
    inside = d2 <= MATCH_D2
    # likelier than a landmark anywhere in the view (module docstring)
    likely = log_norm[None, :] - 0.5 * d2 >= _log_new_density(params)
    inside &= likely
    if n_lm and inside.any():
        cost = np.where(inside, d2, 1e9)
        ri, ci = linear_sum_assignment(cost)
        for oi, li in zip(ri, ci, strict=True):
            if not inside[oi, li]:
                continue
            others = np.delete(d2[oi], li)
            if others.size and others.min() < d2[oi, li] + AMBIGUITY_MARGIN:
                continue  # a second landmark fits about as well: left out
            st.assoc[rows[oi]] = li
            matched[oi] = True
    new = []
    for oi, row in enumerate(rows):
        if matched[oi]:
            continue
        if inside[oi].any():
            st.assoc[row] = -1  # ambiguous: left out
            continue
        b = pose[2] + graph.obs_b[row]
        new.append((row, pose[0] + graph.obs_r[row] * math.cos(b),
                    pose[1] + graph.obs_r[row] * math.sin(b)))
    if new:
        st.lms = np.vstack([st.lms, np.array([[x, y] for _, x, y in new])])
        for k, (row, _, _) in enumerate(new):
            st.assoc[row] = n_lm + k


def _drop_landmarks(assoc: IntArray, lms: FloatArray, keep: BoolArray
                    ) -> tuple[IntArray, FloatArray]:
    """The association and map without the landmarks ``keep`` leaves out: the kept ones
    renumbered in order, an observation of a dropped one left out (-1)."""
    remap = np.full(lms.shape[0], -1, dtype=np.int64)
    remap[keep] = np.arange(int(keep.sum()))
    return np.where(assoc >= 0, remap[np.maximum(assoc, 0)], -1), lms[keep]


def _reported(st: _State, min_observations: int) -> BoolArray:
    """Which landmarks of ``st`` have at least ``min_observations`` observations: those a
    result reports."""
    return np.bincount(st.assoc[st.assoc >= 0], minlength=st.lms.shape[0]) >= min_observations


def _log_new_density(params: SLAMParams) -> float:
    """The log density (1/(m rad)) of a landmark equally likely anywhere in the sensor's
    view: ranges up to ``params.max_range``, bearings over ``params.fov``."""
    return -math.log(params.max_range * params.fov)


def _merge_duplicates(graph: _Graph | _JointGraph, st: _State, lm_cov: FloatArray) -> int:
    """Merge landmark pairs that are one landmark mapped twice: their difference is within
    the match gate of zero under their joint covariance ``lm_cov`` (2L, 2L) and no step
    observed both. The observations of the later one move to the earlier; the number of
    merges."""
    n_lm = st.lms.shape[0]
    if n_lm < 2:
        return 0
    obs = st.assoc >= 0
    steps_of = [set(graph.obs_node[obs & (st.assoc == k)].tolist()) for k in range(n_lm)]
    gone = np.zeros(n_lm, dtype=bool)
    merges = 0
    for i in range(n_lm):
        if gone[i]:
            continue
        for j in range(i + 1, n_lm):
            if gone[j] or np.hypot(*(st.lms[i] - st.lms[j])) > MERGE_DISTANCE:
                continue
            si, sj = slice(2 * i, 2 * i + 2), slice(2 * j, 2 * j + 2)
            cov = lm_cov[si, si] + lm_cov[sj, sj] - lm_cov[si, sj] - lm_cov[sj, si]
            d = st.lms[i] - st.lms[j]
            if d @ np.linalg.solve(cov + 1e-12 * np.eye(2), d) > MATCH_D2:
                continue
            if steps_of[i] & steps_of[j]:
                continue  # seen side by side: two landmarks
            st.assoc[st.assoc == j] = i
            steps_of[i] |= steps_of[j]
            gone[j] = True
            merges += 1
    if merges:
        st.assoc, st.lms = _drop_landmarks(st.assoc, st.lms, ~gone)
    return merges


def _compatible(graph: _Graph, st: _State, before: _State, recent: IntArray, last: int) -> bool:
    """Whether the solve that took in the matches ``recent`` kept them and every earlier
    measurement consistent: no recent match outside the gate after it, and no more earlier
    measurements outside the gate than before it (a joint-compatibility check after the
    fact: a wrong match is absorbed by turning the map, which pushes others out)."""
    def outside(state: _State) -> FloatArray:
        _, _, sel, d2 = graph.residuals(state.poses, state.bias, state.scale, state.lms,
                                        state.assoc,
                                        state.w, 1, last, jacobian=False)
        out = np.zeros(st.assoc.size, dtype=bool)
        out[sel] = d2 > MATCH_D2
        return out

    now = outside(st)
    if now[recent].any():
        return False
    earlier = np.ones(st.assoc.size, dtype=bool)
    earlier[recent] = False
    was = outside(_State(before.poses, before.bias, before.scale, before.lms, st.assoc,
                         before.w))
    return int((now & earlier).sum()) <= int((was & earlier).sum())


def _reassociate(graph: _Graph | _JointGraph, st: _State, params: SLAMParams) -> None:
    """Associate every observation again against the solved map (module docstring); no new
    landmarks, the poses held (their covariance is the measurement's only)."""
    r_cov = np.diag([params.var_range, params.var_bearing])
    steps = graph.obs_node
    new_assoc = np.full_like(st.assoc, -1)
    for node in np.unique(steps):
        rows = np.flatnonzero(steps == node)
        pose = st.poses[node]
        dx, dy = st.lms[:, 0] - pose[0], st.lms[:, 1] - pose[1]
        dist = np.maximum(np.hypot(dx, dy), 1e-6)
        z_hat = np.column_stack([dist, wrap_angle(np.arctan2(dy, dx) - pose[2])])
        v_r = graph.obs_r[rows][:, None] - z_hat[None, :, 0]
        v_b = wrap_angle(graph.obs_b[rows][:, None] - z_hat[None, :, 1])
        d2 = v_r**2 / r_cov[0, 0] + v_b**2 / r_cov[1, 1]
        cost = np.where(d2 <= MATCH_D2, d2, 1e9)
        ri, ci = linear_sum_assignment(cost)
        for oi, li in zip(ri, ci, strict=True):
            if d2[oi, li] <= MATCH_D2:
                new_assoc[rows[oi]] = li
    st.assoc = new_assoc


def smooth_log(log: SLAMLog, params: SLAMParams | None = None, *,
               known_correspondence: bool | None = None, node_every: int = 10,
               window_s: float = 30.0, full_every_s: float = 60.0,
               solve_every_s: float = 1.0, outlier_d2: float = MATCH_D2,
               min_observations: int = 3, max_iterations: int = 50,
               hypotheses: bool = True, loop_closure: bool = True) -> SmootherResult:
    """The maximum a posteriori path and map of ``log`` (module docstring).

    ``known_correspondence`` defaults to ``params.known_correspondence``; with it the log
    must carry ``obs_id``. Without it and with ``hypotheses``, the association is run under
    two motion models and the likelier solution is kept (module docstring, "Two association
    hypotheses"); with ``loop_closure``, missed loop closures are then made where they lower
    the score (module docstring, "Missed loop closures")."""
    params = SLAMParams() if params is None else params
    known = params.known_correspondence if known_correspondence is None else known_correspondence
    if known and log.obs_id is None:
        raise ValueError("known correspondence needs a log with obs_id (landmark ids)")
    run = _run_settings(node_every, window_s, full_every_s, solve_every_s, outlier_d2,
                        max_iterations)
    start = time.perf_counter()
    graph, st, scores, kept, closures, score = _smooth_alone(
        log, params, known, run, hypotheses, loop_closure)
    ids = np.unique(np.asarray(log.obs_id)) if known else None
    return _result(log, graph, st, ids, min_observations, time.perf_counter() - start,
                   scores, kept, closures, score)


def _run_settings(node_every: int, window_s: float, full_every_s: float,
                  solve_every_s: float, outlier_d2: float, max_iterations: int
                  ) -> dict[str, Any]:
    """The settings of :func:`_solve`, checked."""
    if node_every < 1:
        raise ValueError(f"node_every must be >= 1 step, got {node_every!r}")
    if not window_s > 0.0 or not full_every_s > 0.0 or not outlier_d2 > 0.0:
        raise ValueError(f"window_s, full_every_s and outlier_d2 must be > 0, got "
                         f"{window_s!r}, {full_every_s!r}, {outlier_d2!r}")
    if not solve_every_s >= 0.0:
        raise ValueError(f"solve_every_s must be >= 0 s, got {solve_every_s!r}")
    return dict(node_every=node_every, window_s=window_s, full_every_s=full_every_s,
                solve_every_s=solve_every_s, outlier_d2=outlier_d2,
                max_iterations=max_iterations)


def _smooth_alone(log: SLAMLog, params: SLAMParams, known: bool, run: dict[str, Any],
                  hypotheses: bool, loop_closure: bool
                  ) -> tuple[_Graph, _State, list[float], int, int, float]:
    """:func:`smooth_log`'s solve: the graph, the kept state, the hypotheses' scores, the
    kept one, the loop closures made and the kept state's score."""
    outlier_d2, max_iterations = run["outlier_d2"], run["max_iterations"]
    graph = _Graph(log, params, run["node_every"])
    st = _solve(log, graph, params, known, **run)
    scores = [_association_score(graph, st, params, outlier_d2)] if not known else []
    kept = 0
    if not known and hypotheses:
        other = alternative_motion_model(params)
        alt = _solve(log, _Graph(log, other, run["node_every"]), other, False, **run)
        # the other hypothesis' association, solved and scored under params' own model
        cand = _State(alt.poses, np.zeros(graph.n), alt.scale, alt.lms, alt.assoc,
                      np.ones(alt.assoc.size), alt.iterations)
        _gauss_newton(graph, cand, 1, graph.n, max_iterations, outlier_d2, 1e-9)
        scores.append(_association_score(graph, cand, params, outlier_d2))
        if scores[1] < scores[0]:
            cand.iterations += st.iterations
            st, kept = cand, 1
        else:
            st.iterations += cand.iterations
    score, closures = (scores[kept] if scores else math.nan), 0
    if not known and loop_closure:
        st, score, closures = _close_loops(graph, st, params, outlier_d2, max_iterations,
                                           score)
    return graph, st, scores, kept, closures, score


def _result(log: SLAMLog, graph: _Graph, st: _State, ids: IntArray | None,
            min_observations: int, runtime: float, scores: list[float], kept: int,
            closures: int, score: float, frame_turn: FloatArray | None = None
            ) -> SmootherResult:
    """The :class:`SmootherResult` of a solved state: the landmarks with at least
    ``min_observations`` observations (``ids``: the log's landmark ids of ``st.lms``' rows
    with known correspondence, else None) and the poses at every step; ``frame_turn`` the
    transform a joint solve started the robot from (None: not turned)."""
    keep = _reported(st, min_observations)
    landmark_ids = ids[keep] if ids is not None else np.arange(int(keep.sum()))
    association, landmarks = _drop_landmarks(st.assoc, st.lms, keep)
    poses = _interpolate(log, graph, st.poses)
    _LOG.info("smoothed %d steps (%d nodes, %d landmarks, hypothesis %d of %d, %d loop "
              "closures) in %.1f s, %d iterations", log.n_steps, graph.n, int(keep.sum()),
              kept + 1, max(len(scores), 1), closures, runtime, st.iterations)
    return SmootherResult(np.asarray(log.times, dtype=np.float64), poses, landmarks,
                          np.asarray(landmark_ids, dtype=np.int64), association,
                          1.0 + st.scale, np.asarray(log.times[graph.nodes], dtype=np.float64),
                          st.bias.copy(), graph.n,
                          st.iterations, runtime, np.asarray(scores, dtype=np.float64), kept,
                          closures, score,
                          np.zeros(0) if frame_turn is None else np.array(frame_turn, float))


def smooth_logs(logs: Sequence[SLAMLog], params: SLAMParams | None = None, *,
                known_correspondence: bool | None = None, node_every: int = 10,
                window_s: float = 30.0, full_every_s: float = 60.0,
                solve_every_s: float = 1.0, outlier_d2: float = MATCH_D2,
                min_observations: int = 3, max_iterations: int = 50,
                align_frames: bool = True) -> list[SmootherResult]:
    """The joint maximum a posteriori paths and map of several robots' logs of one
    recording (module docstring, "Several robots"): each log smoothed alone (as
    :func:`smooth_log`), then one solve over all paths and one map. With known
    correspondence (default ``params.known_correspondence``) the robots share the
    landmarks by id; without it, with ``align_frames``, a robot whose map fits the others'
    far better turned is turned onto them first (:func:`frame_alignments`), then the
    robots' landmarks are merged where they are one landmark under the joint covariance,
    every observation is associated again and the whole solved, twice. One result per
    log, in order, its map the landmarks that robot observed at least
    ``min_observations`` times."""
    return smooth_recording(logs, params, known_correspondence=known_correspondence,
                            node_every=node_every, window_s=window_s,
                            full_every_s=full_every_s, solve_every_s=solve_every_s,
                            outlier_d2=outlier_d2, min_observations=min_observations,
                            max_iterations=max_iterations, align_frames=align_frames)[1]


def smooth_recording(logs: Sequence[SLAMLog], params: SLAMParams | None = None, *,
                     known_correspondence: bool | None = None, node_every: int = 10,
                     window_s: float = 30.0, full_every_s: float = 60.0,
                     solve_every_s: float = 1.0, outlier_d2: float = MATCH_D2,
                     min_observations: int = 3, max_iterations: int = 50,
                     align_frames: bool = True
                     ) -> tuple[list[SmootherResult], list[SmootherResult]]:
    """:func:`smooth_logs` with the solutions alone it starts from: (every log smoothed
    alone, as :func:`smooth_log` gives it with its defaults; the joint results), one per
    log each, in order. A replay that reports both pays for the solves alone once."""
    params = SLAMParams() if params is None else params
    known = params.known_correspondence if known_correspondence is None else known_correspondence
    logs = list(logs)
    if not logs:
        raise ValueError("smooth_logs needs at least one log, got none")
    for k, log in enumerate(logs):
        if known and log.obs_id is None:
            raise ValueError(f"smooth_logs: log {k} has no obs_id: with known correspondence "
                             f"the joint solve shares landmarks by id")
    run = _run_settings(node_every, window_s, full_every_s, solve_every_s, outlier_d2,
                        max_iterations)
    graphs, states, alone = [], [], []
    for log in logs:
        start = time.perf_counter()
        graph, st, scores, kept, made, score = _smooth_alone(log, params, known, run, True,
                                                             True)
        graphs.append(graph)
        states.append(st)
        ids_alone = np.unique(np.asarray(log.obs_id)) if known else None
        alone.append(_result(log, graph, st, ids_alone, min_observations,
                             time.perf_counter() - start, scores, kept, made, score))
    start = time.perf_counter()
    joint = _JointGraph(graphs)
    ids: IntArray | None = None
    turned: list[tuple[FloatArray, list[int]] | None] = [None] * len(logs)
    if known:
        ids = np.unique(np.concatenate([np.asarray(log.obs_id) for log in logs]))
        st = _joint_by_id(logs, states, ids)
        _gauss_newton(joint, st, 1, joint.n, max_iterations, outlier_d2, 1e-9)
    else:
        st = _joint_merged(joint, states, [None] * len(states), params, max_iterations,
                           outlier_d2)
        found = _frames(states, min_observations) if align_frames else []
        n_found = sum(f is not None for f in found)
        if n_found:
            # a turned robot's whole path after its first node and its whole map moved (the
            # ramp of a loop closure over its first odometry factor, every landmark "later")
            moved = [s if f is None else
                     _apply_copy(g, s, f[0], [], np.full(s.lms.shape[0], g.n), (0, 1))
                     for g, s, f in zip(graphs, states, found, strict=True)]
            cand = _joint_merged(joint, moved, found, params, max_iterations, outlier_d2)
            scores = (_association_score(joint, cand, params, outlier_d2),
                      _association_score(joint, st, params, outlier_d2))
            _LOG.debug("joint solve with %d frames turned: score %.1f against %.1f",
                       n_found, *scores)
            if scores[0] < scores[1]:
                st, turned = cand, found
    joint_s = time.perf_counter() - start
    _LOG.info("joint solve of %d logs (%d nodes, %d landmarks, %d frames turned): %.1f s, "
              "%d iterations", len(logs), joint.n, st.lms.shape[0],
              sum(f is not None for f in turned), joint_s, st.iterations)
    out = []
    for i, (log, graph) in enumerate(zip(logs, graphs, strict=True)):
        a, b = joint.node_start[i], joint.node_start[i + 1]
        oa, ob = joint.obs_start[i], joint.obs_start[i + 1]
        own = _State(st.poses[a:b], st.bias[a:b], st.scale[2 * i:2 * i + 2], st.lms,
                     st.assoc[oa:ob], st.w[oa:ob], states[i].iterations + st.iterations)
        out.append(_result(log, graph, own, ids, min_observations,
                           alone[i].runtime_s + joint_s / len(logs), [], 0,
                           alone[i].loop_closures, math.nan,
                           None if turned[i] is None else turned[i][0]))
    return alone, out


def _frames(states: Sequence[_State], min_observations: int
            ) -> list[tuple[FloatArray, list[int]] | None]:
    """:func:`frame_alignments` of the robots' maps alone, each of the landmarks it
    observed at least ``min_observations`` times (those it reports), the rows paired given
    in its whole map."""
    kept = [np.flatnonzero(_reported(s, min_observations)) for s in states]
    found = frame_alignments([s.lms[k] for s, k in zip(states, kept, strict=True)])
    return [None if f is None else (f[0], k[f[1]].tolist())
            for f, k in zip(found, kept, strict=True)]


def _joint_by_id(logs: Sequence[SLAMLog], states: Sequence[_State], ids: IntArray) -> _State:
    """The joint start with known correspondence: one landmark per id, at the mean of the
    robots' estimates (each off by its frame's error)."""
    total, seen = np.zeros((ids.size, 2)), np.zeros(ids.size)
    assoc = []
    for log, st in zip(logs, states, strict=True):
        rows = np.searchsorted(ids, np.unique(np.asarray(log.obs_id)))
        total[rows] += st.lms
        seen[rows] += 1.0
        assoc.append(rows[st.assoc])
    return _stack(states, total / seen[:, None], assoc)


def _stack(states: Sequence[_State], lms: FloatArray, assoc: Sequence[IntArray]) -> _State:
    """The robots' states as one joint state over the map ``lms``."""
    return _State(np.concatenate([s.poses for s in states]),
                  np.concatenate([s.bias for s in states]),
                  np.concatenate([s.scale for s in states]), lms,
                  np.concatenate(assoc), np.concatenate([s.w for s in states]))


def _joint_merged(joint: _JointGraph, states: Sequence[_State],
                  found: Sequence[tuple[FloatArray, list[int]] | None], params: SLAMParams,
                  max_iterations: int, outlier_d2: float) -> _State:
    """The joint solve without known correspondence: every robot's landmarks apart, those
    of a turned robot (``found``, :func:`frame_alignments`) that the turn paired merged into
    the nearest of another robot's, solved, then merged under the joint covariance and
    associated again (:func:`_merge_and_reassociate`)."""
    start_lm = np.cumsum([0] + [s.lms.shape[0] for s in states])
    owner = np.repeat(np.arange(len(states)), np.diff(start_lm))
    st = _stack(states, np.concatenate([s.lms for s in states]),
                [np.where(s.assoc >= 0, s.assoc + a, -1)
                 for s, a in zip(states, start_lm, strict=False)])
    gone = np.zeros(st.lms.shape[0], dtype=bool)
    for i, f in enumerate(found):
        if f is None:
            continue
        others = np.flatnonzero((owner != i) & ~gone)
        for k in f[1]:
            row = start_lm[i] + k
            dist = np.hypot(*(st.lms[others] - st.lms[row]).T)
            near = int(np.argmin(dist))
            if dist[near] < LOOP_TOLERANCE:
                st.assoc[st.assoc == row] = others[near]
                gone[row] = True
    if gone.any():
        st.assoc, st.lms = _drop_landmarks(st.assoc, st.lms, ~gone)
    hess = _gauss_newton(joint, st, 1, joint.n, max_iterations, outlier_d2, 1e-9)
    _merge_and_reassociate(joint, st, params, hess, max_iterations, outlier_d2)
    return st


def frame_alignments(maps: Sequence[FloatArray], tolerance: float = LOOP_TOLERANCE
                     ) -> list[tuple[FloatArray, list[int]] | None]:
    """For every robot's map (landmarks (L, 2) of its solution alone), the rigid transform
    (angle, x, y) that brings it onto the other robots' maps and the rows of its landmarks
    that transform pairs with theirs, or None when its map fits in place (module docstring,
    "Several robots"). A transform is kept when it pairs at least ``FRAME_GAIN`` times as
    many landmarks as lie within ``tolerance`` of the others' in place, and
    ``FRAME_MIN_GAIN`` more (:func:`_frame_alignment`). One robot is turned at a time, the
    one whose transform gains most, and the rest are tried again against the turned map:
    two robots whose maps disagree are not both turned onto each other."""
    maps = [np.asarray(m, dtype=np.float64).reshape(-1, 2) for m in maps]
    out: list[tuple[FloatArray, list[int]] | None] = [None] * len(maps)
    left = set(range(len(maps)))
    while left:
        tried = {i: _frame_alignment(maps, i, tolerance) for i in sorted(left)}
        left = {i for i, found in tried.items() if found is not None}
        if not left:
            break
        best = max(sorted(left), key=lambda i: tried[i][2])  # the first of equal gains
        transform, rows, gain = tried[best]
        _LOG.debug("robot %d: map turned by %.1f deg onto the others' (%d landmarks more "
                   "paired than in place)", best, math.degrees(transform[0]), gain)
        out[best] = (transform, rows)
        maps[best] = _rotate_points(maps[best], transform)
        left.discard(best)
    return out


def _frame_alignment(maps: Sequence[FloatArray], i: int, tolerance: float
                     ) -> tuple[FloatArray, list[int], int] | None:
    """The transform of :func:`frame_alignments` for robot ``i`` against all the others'
    maps, the rows it pairs and how many more than in place; None when it gains too little.
    The others' landmarks are taken one per post (:func:`_cluster`); the transform is the
    best of :func:`_rigid_copies` between the two maps."""
    mine = maps[i]
    rest = [m for k, m in enumerate(maps) if k != i and m.shape[0]]
    if not rest or mine.shape[0] < 3:
        return None
    ref = _cluster(np.concatenate(rest), tolerance)
    both = np.vstack([ref, mine])
    side = np.r_[np.zeros(ref.shape[0], dtype=np.int64), np.ones(mine.shape[0], np.int64)]
    apart = ~((side == 0)[:, None] & (side == 1)[None, :])  # pairs across the two only
    found = _rigid_copies(both, side, apart, tolerance, max_proposals=1)
    if not found:
        return None
    transform, pairs = found[0]
    gap = np.hypot(mine[:, None, 0] - ref[None, :, 0], mine[:, None, 1] - ref[None, :, 1])
    in_place = int((gap.min(axis=1) < tolerance).sum())
    if len(pairs) < FRAME_GAIN * in_place or len(pairs) < in_place + FRAME_MIN_GAIN:
        return None
    return transform, [j - ref.shape[0] for _, j in pairs], len(pairs) - in_place


def _cluster(points: FloatArray, tolerance: float) -> FloatArray:
    """One point per post: each of ``points`` in turn joins the first group whose mean lies
    within ``tolerance`` of it, or starts one; the groups' means."""
    sums: list[FloatArray] = []
    counts: list[int] = []
    for q in points:
        for k, total in enumerate(sums):
            if math.hypot(*(total / counts[k] - q)) < tolerance:
                sums[k] = total + q
                counts[k] += 1
                break
        else:
            sums.append(q.copy())
            counts.append(1)
    return np.array([total / c for total, c in zip(sums, counts, strict=True)])


def alternative_motion_model(params: SLAMParams) -> SLAMParams:
    """The motion model of the second association hypothesis: ``params`` with the
    turn-rate process of :data:`HYPOTHESIS_TURN_RATE` when they have none, without it
    (the white model) when they have one."""
    if params.turn_rate_noise_sd > 0.0:
        return replace(params, turn_rate_noise_sd=0.0, turn_rate_noise_time_constant_s=0.0)
    sd, tau = HYPOTHESIS_TURN_RATE
    return replace(params, turn_rate_noise_sd=sd, turn_rate_noise_time_constant_s=tau)


def _association_score(graph: _Graph, st: _State, params: SLAMParams,
                      outlier_d2: float = MATCH_D2) -> float:
    """-2 log of a solved association hypothesis' posterior, up to a constant shared by
    the hypotheses of one log: the robust cost (priors, odometry, each measurement's
    squared Mahalanobis distance capped at ``outlier_d2``) plus
    :func:`landmark_penalty` for every landmark and every observation left out."""
    used = np.unique(st.assoc[st.assoc >= 0]).size
    left = int((st.assoc < 0).sum())
    return _robust_cost(graph, st, outlier_d2) + landmark_penalty(params) * (used + left)


def _robust_cost(graph: _Graph, st: _State, outlier_d2: float) -> float:
    """The cost of ``st`` over the whole graph with every measurement's squared
    Mahalanobis distance capped at ``outlier_d2`` (its weights ``st.w`` taken out)."""
    res, _, sel, d2 = graph.residuals(st.poses, st.bias, st.scale, st.lms, st.assoc, st.w,
                                      1, graph.n, jacobian=False)
    weighted = st.w[sel] * d2
    return float(res @ res) - float(weighted.sum()) + float(np.minimum(d2, outlier_d2).sum())


def landmark_penalty(params: SLAMParams) -> float:
    """What one landmark (or one observation left out) costs in a hypothesis' score: -2 log
    of the ratio between the density of a landmark anywhere in the view (``1 /
    (max_range fov)``, the new-landmark density of the association) and the measurement
    model's peak density ``1 / (2 pi sd_range sd_bearing)``: the first observation of a
    landmark is explained by the former, every other one by the latter."""
    peak = 2.0 * math.pi * math.sqrt(params.var_range * params.var_bearing)
    return 2.0 * (math.log(params.max_range * params.fov) - math.log(peak))


def _solve(log: SLAMLog, graph: _Graph, params: SLAMParams, known: bool, *, node_every: int,
           window_s: float, full_every_s: float, solve_every_s: float, outlier_d2: float,
           max_iterations: int) -> _State:
    """One pass of the smoother over ``log`` (module docstring): the incremental solves
    with the association, the solve over everything and, without known correspondence,
    the merge, re-association and solve twice; the final state."""
    n_obs = graph.obs_r.size
    if known:
        ids, assoc = np.unique(np.asarray(log.obs_id), return_inverse=True)
        assoc = assoc.astype(np.int64)
        lms = np.full((ids.size, 2), np.nan)
    else:
        assoc, lms = np.full(n_obs, -1, dtype=np.int64), np.zeros((0, 2))
    st = _State(np.empty((graph.n, 3)), np.zeros(graph.n), np.zeros(2), lms,
                np.full(n_obs, -1, dtype=np.int64), np.ones(n_obs))
    st.poses[0] = graph.x0
    node_times = log.times[graph.nodes]
    window_nodes = max(1, int(round(window_s / (node_every * log.dt))))
    last_full = last_solve = node_times[0]
    pending = False  # matched observations not solved for yet
    recent: list[int] = []  # observations matched to a mapped landmark since the last solve
    joint = np.diag([0.0, 0.0, 0.0, params.turn_rate_noise_sd**2])
    done = 1  # nodes 0 .. done - 1 are estimated
    for node in np.unique(graph.obs_node):
        # dead reckoning up to this node, the newest pose's covariance propagated with it
        for k in range(done, node + 1):
            rel = graph.rel(k - 1, st.scale, st.bias[k - 1])
            st.poses[k] = _compose(st.poses[k - 1], rel)
            st.bias[k] = graph.bias_a[k - 1] * st.bias[k - 1]
            th = st.poses[k - 1, 2]
            c, s = math.cos(th), math.sin(th)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            rx, ry = rel[:2]
            f = np.zeros((_NS, _NS))
            f[:3, :3] = [[1.0, 0.0, -s * rx - c * ry], [0.0, 1.0, c * rx - s * ry],
                         [0.0, 0.0, 1.0]]
            f[:3, 3] = rot @ graph.jac_bias[k - 1]
            f[3, 3] = graph.bias_a[k - 1]
            # f applied to the node's rows and columns (the landmarks do not move)
            joint[:_NS, :] = f @ joint[:_NS, :]
            joint[:, :_NS] = joint[:, :_NS] @ f.T
            joint[:3, :3] += rot @ graph.covs[k - 1] @ rot.T
            joint[3, 3] += graph.bias_q[k - 1]
        done = node + 1
        rows = np.flatnonzero(graph.obs_node == node)
        if known:
            st.assoc[rows] = assoc[rows]
            for row in rows:
                if np.isnan(st.lms[assoc[row], 0]):
                    b = st.poses[node, 2] + graph.obs_b[row]
                    st.lms[assoc[row]] = (st.poses[node, 0] + graph.obs_r[row] * math.cos(b),
                                          st.poses[node, 1] + graph.obs_r[row] * math.sin(b))
        else:
            n_before = st.lms.shape[0]
            _associate_step(graph, st, rows, st.poses[node], joint, params)
            recent.extend(rows[(st.assoc[rows] >= 0) & (st.assoc[rows] < n_before)].tolist())
            if st.lms.shape[0] > n_before:
                grow = st.lms.shape[0] - n_before
                j2 = np.diag(np.full(joint.shape[0] + 2 * grow, _NEW_LANDMARK_VAR))
                j2[: joint.shape[0], : joint.shape[0]] = joint
                joint = j2
        pending |= bool(np.any(st.assoc[rows] >= 0))
        if not pending or node_times[node] - last_solve < solve_every_s:
            continue
        full = node_times[node] - last_full >= full_every_s
        first = 1 if full else max(1, done - window_nodes)
        if full:
            last_full = node_times[node]
        before = _State(st.poses.copy(), st.bias.copy(), st.scale.copy(), st.lms.copy(),
                        st.assoc.copy(), st.w.copy())
        hess = _gauss_newton(graph, st, first, done, 10, outlier_d2)
        if recent and not _compatible(graph, st, before, np.array(recent), done):
            # the new matches push other measurements out of their gates: undo them
            st.poses, st.bias, st.scale, st.lms, st.w = (before.poses, before.bias, before.scale,
                                                         before.lms, before.w)
            st.assoc[recent] = -1
            hess = _gauss_newton(graph, st, first, done, 10, outlier_d2)
        recent = []
        last_solve, pending = node_times[node], False
        if not known:
            _, joint = _covariances(hess, graph, first, done, st.lms.shape[0])
            if full and _merge_duplicates(graph, st, joint[_NS:, _NS:]):
                hess = _gauss_newton(graph, st, first, done, 10, outlier_d2)
                _, joint = _covariances(hess, graph, first, done, st.lms.shape[0])
    for k in range(done, graph.n):
        st.poses[k] = _compose(st.poses[k - 1], graph.rel(k - 1, st.scale, st.bias[k - 1]))
        st.bias[k] = graph.bias_a[k - 1] * st.bias[k - 1]
    hess = _gauss_newton(graph, st, 1, graph.n, max_iterations, outlier_d2, 1e-9)
    if not known:
        _merge_and_reassociate(graph, st, params, hess, max_iterations, outlier_d2)
    return st


def _merge_and_reassociate(graph: _Graph | _JointGraph, st: _State, params: SLAMParams,
                           hess: sps.csc_matrix, max_iterations: int, outlier_d2: float
                           ) -> None:
    """Twice: merge duplicates under the covariance of the solve ``hess`` came from,
    associate every observation again and solve over everything (module docstring)."""
    for _ in range(2):
        _, joint = _covariances(hess, graph, 1, graph.n, st.lms.shape[0])
        _merge_duplicates(graph, st, joint[_NS:, _NS:])
        _reassociate(graph, st, params)
        hess = _gauss_newton(graph, st, 1, graph.n, max_iterations, outlier_d2, 1e-9)


def _interpolate(log: SLAMLog, graph: _Graph, node_poses: FloatArray) -> FloatArray:
    """Poses at every step: the odometry composed from the node before each step, its end
    error spread linearly over the segment."""
    out = np.empty((log.n_steps + 1, 3))
    for i in range(graph.n):
        a = int(graph.nodes[i])
        out[a] = node_poses[i]
        if i + 1 == graph.n:
            b = log.n_steps + 1
        else:
            b = int(graph.nodes[i + 1])
        pose = node_poses[i]
        chain = [pose]
        for t in range(a, b - 1):
            pose = _compose(pose, log.odometry[t])
            chain.append(pose)
        if i + 1 < graph.n and b - a > 1:
            end = _compose(chain[-1], log.odometry[b - 1])
            err = node_poses[i + 1] - end
            err[2] = wrap_angle(err[2])
            frac = np.arange(b - a)[:, None] / (b - a)
            chain = np.array(chain) + frac * err
            chain[:, 2] = wrap_angle(chain[:, 2])
        out[a:b] = np.asarray(chain)
    return out


def _landmark_steps(graph: _Graph, st: _State) -> tuple[IntArray, BoolArray]:
    """The first node that observed each landmark and which landmark pairs one step
    observed together, (L,) and (L, L) bool."""
    n_lm = st.lms.shape[0]
    obs = st.assoc >= 0
    node_of, lm_of = graph.obs_node[obs], st.assoc[obs]
    first = np.full(n_lm, graph.n, dtype=np.int64)
    np.minimum.at(first, lm_of, node_of)
    together = np.zeros((n_lm, n_lm), dtype=bool)
    order = np.argsort(node_of, kind="stable")
    node_of, lm_of = node_of[order], lm_of[order]
    cuts = np.flatnonzero(np.diff(node_of)) + 1
    for group in np.split(lm_of, cuts):
        together[np.ix_(group, group)] = True
    return first, together


def _rigid_copies(lms: FloatArray, first: IntArray, together: BoolArray,
                  tolerance: float = LOOP_TOLERANCE, min_pairs: int = 3,
                  max_proposals: int = 3) -> list[tuple[FloatArray, list[tuple[int, int]]]]:
    """Rigid transforms that map landmarks mapped later onto landmarks mapped earlier that
    no step observed with them: a part of the map mapped twice in two frames (a missed loop
    closure). Each proposal is (rotation angle, translation) with its one-to-one pairs
    (earlier, later); found by taking every two candidate pairs whose distances agree
    within ``tolerance`` and counting the pairs the transform they define brings within
    ``tolerance``, refined by least squares over its pairs. A proposal that shares half its
    pairs with a better one is the same copy and left out."""
    ii, jj = np.nonzero((first[:, None] < first[None, :]) & ~together)
    if ii.size < min_pairs:
        return []
    a, b = lms[ii], lms[jj]
    p, q = np.triu_indices(ii.size, 1)
    d_a = np.hypot(*(a[p] - a[q]).T)
    d_b = np.hypot(*(b[p] - b[q]).T)
    ok = ((np.abs(d_a - d_b) < tolerance) & (d_a > 2.0 * tolerance)
          & (ii[p] != ii[q]) & (jj[p] != jj[q]) & (ii[p] != jj[q]) & (jj[p] != ii[q]))
    p, q = p[ok], q[ok]
    if p.size == 0:
        return []
    va, vb = a[p] - a[q], b[p] - b[q]
    phi = np.arctan2(va[:, 1], va[:, 0]) - np.arctan2(vb[:, 1], vb[:, 0])
    c, s = np.cos(phi), np.sin(phi)
    mid_a, mid_b = 0.5 * (a[p] + a[q]), 0.5 * (b[p] + b[q])
    tx = mid_a[:, 0] - (c * mid_b[:, 0] - s * mid_b[:, 1])
    ty = mid_a[:, 1] - (s * mid_b[:, 0] + c * mid_b[:, 1])
    counts = _pairs_within(c, s, tx, ty, a, b, tolerance)

    def pairs_under(transform: FloatArray) -> list[tuple[int, int]]:
        """One-to-one pairs within ``tolerance`` under ``transform``, closest first."""
        moved = _rotate_points(b, transform)
        err = np.hypot(moved[:, 0] - a[:, 0], moved[:, 1] - a[:, 1])
        pairs: list[tuple[int, int]] = []
        used: set[int] = set()
        for m in np.argsort(err, kind="stable"):
            if err[m] >= tolerance:
                break
            if ii[m] in used or jj[m] in used:
                continue
            used |= {int(ii[m]), int(jj[m])}
            pairs.append((int(ii[m]), int(jj[m])))
        return pairs

    out: list[tuple[FloatArray, list[tuple[int, int]]]] = []
    seen: list[frozenset] = []
    for k in np.argsort(-counts, kind="stable"):
        if counts[k] < min_pairs or len(out) == max_proposals:
            break
        transform = np.array([phi[k], tx[k], ty[k]])
        pairs = pairs_under(transform)
        if len(pairs) >= 2:  # refined by least squares over its pairs, then paired again
            i, j = np.array(pairs).T
            transform = _fit_rigid(lms[i], lms[j])
            pairs = pairs_under(transform)
        key = frozenset(pairs)
        if len(pairs) < min_pairs or any(2 * len(key & other) >= len(key) for other in seen):
            continue  # too few pairs, or mostly those of a better proposal
        seen.append(key)
        out.append((transform, pairs))
    return out


@njit(cache=True)
def _pairs_within(c: FloatArray, s: FloatArray, tx: FloatArray, ty: FloatArray,
                  a: FloatArray, b: FloatArray, tolerance: float) -> IntArray:
    """For every transform m (rotation ``c[m], s[m]`` = cos, sin, translation ``tx[m],
    ty[m]``), how many candidate pairs k it brings within ``tolerance``: ``b[k]`` moved
    onto ``a[k]``. The vote of :func:`_rigid_copies`, a plain loop over transforms and
    pairs (compiled: the count is transforms x pairs, up to 10^8)."""
    counts = np.zeros(c.shape[0], dtype=np.int64)
    for m in range(c.shape[0]):
        n = 0
        for k in range(a.shape[0]):
            mx = c[m] * b[k, 0] - s[m] * b[k, 1] + tx[m]
            my = s[m] * b[k, 0] + c[m] * b[k, 1] + ty[m]
            if math.hypot(mx - a[k, 0], my - a[k, 1]) < tolerance:
                n += 1
        counts[m] = n
    return counts


def _rotate_points(points: FloatArray, transform: FloatArray) -> FloatArray:
    """``points`` (N, 2) under the rigid transform (angle, x, y)."""
    c, s = math.cos(transform[0]), math.sin(transform[0])
    return np.column_stack([c * points[:, 0] - s * points[:, 1] + transform[1],
                            s * points[:, 0] + c * points[:, 1] + transform[2]])


def _fit_rigid(a: FloatArray, b: FloatArray) -> FloatArray:
    """The rigid transform (angle, x, y) that brings ``b`` closest to ``a`` in least
    squares (the 2-D Kabsch / Umeyama fit without scale)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (b - cb).T @ (a - ca)
    phi = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = math.cos(phi), math.sin(phi)
    return np.array([phi, ca[0] - (c * cb[0] - s * cb[1]), ca[1] - (s * cb[0] + c * cb[1])])


def _apply_copy(graph: _Graph, st: _State, transform: FloatArray, pairs: list[tuple[int, int]],
                first: IntArray, ramp: tuple[int, int]) -> _State:
    """``st`` with the nodes from ``ramp[1]`` on and the landmarks first seen there moved by
    ``transform``, each later landmark of ``pairs`` merged into its earlier one, and the
    nodes of ``ramp[0] .. ramp[1]`` turned about the transform's pivot by a part of its
    angle that grows with the odometry's heading variance along the ramp (the heading
    error of a stretch on odometry alone builds up where the odometry is least sure: in
    the turns)."""
    phi, tx, ty = transform
    lo, hi = ramp
    cum = np.r_[0.0, np.cumsum(graph.covs[:, 2, 2])]  # heading variance up to each node
    frac = np.clip((cum - cum[lo]) / max(cum[hi] - cum[lo], 1e-300), 0.0, 1.0)
    frac[:lo + 1], frac[hi:] = 0.0, 1.0
    poses, lms = st.poses.copy(), st.lms.copy()
    c, s = math.cos(phi), math.sin(phi)
    on = frac > 0.0  # the nodes before the ramp stay as they are
    if abs(phi) > 1e-6:  # a turn about the pivot, the fixed point of the transform
        pivot = np.linalg.solve(np.array([[1.0 - c, s], [-s, 1.0 - c]]), np.array([tx, ty]))
        ang = frac[on] * phi
        ca, sa = np.cos(ang), np.sin(ang)
        x, y = poses[on, 0] - pivot[0], poses[on, 1] - pivot[1]
        poses[on, 0], poses[on, 1] = ca * x - sa * y + pivot[0], sa * x + ca * y + pivot[1]
        poses[on, 2] = wrap_angle(poses[on, 2] + ang)
    else:  # a shift
        poses[on, 0] += frac[on] * tx
        poses[on, 1] += frac[on] * ty
    moved = first >= hi
    lms[moved] = _rotate_points(lms[moved], transform)
    assoc = st.assoc.copy()
    gone = np.zeros(lms.shape[0], dtype=bool)
    for i, j in pairs:
        assoc[assoc == j] = i
        gone[j] = True
    assoc, lms = _drop_landmarks(assoc, lms, ~gone)
    return _State(poses, st.bias.copy(), st.scale.copy(), lms, assoc, np.ones(assoc.size),
                  st.iterations)


def _ramps(graph: _Graph, st: _State, pairs: list[tuple[int, int]], first: IntArray
           ) -> list[tuple[int, int]]:
    """Where the frame may have turned between a rigid copy and its original: for every
    node that first saw a landmark after the first original and up to the last copy, the
    stretch from the last node before it that saw an original."""
    originals = np.array([i for i, _ in pairs])
    later = np.array([j for _, j in pairs])
    start = int(first[originals].min())
    births = np.unique(first[(first > start) & (first <= first[later].max())])
    seen = np.sort(graph.obs_node[np.isin(st.assoc, originals)])
    out = set()
    for b in births:
        k = np.searchsorted(seen, b) - 1
        out.add((int(seen[k]) if k >= 0 else start, int(b)))
    return sorted(out)


def _close_loops(graph: _Graph, st: _State, params: SLAMParams, outlier_d2: float,
                 max_iterations: int, score: float, rounds: int = 3
                 ) -> tuple[_State, float, int]:
    """Missed loop closures (module docstring): for each rigid copy
    (:func:`_rigid_copies`), the path from the cheapest stretch (:func:`_ramps`) on and
    the copy moved onto the original (:func:`_apply_copy`), solved, merged, associated
    again and solved; the closure that lowers ``score`` most kept, up to ``rounds`` in
    turn; the solution, its score and the number of closures made."""
    base, spent, closures = st.iterations, 0, 0
    for _ in range(rounds):
        first, together = _landmark_steps(graph, st)
        best, best_score = None, score
        for transform, pairs in _rigid_copies(st.lms, first, together):
            ramps = _ramps(graph, st, pairs, first)
            if not ramps:
                continue
            costs = [_robust_cost(graph, _apply_copy(graph, st, transform, pairs, first, ramp),
                                  outlier_d2) for ramp in ramps]
            cand = _apply_copy(graph, st, transform, pairs, first, ramps[int(np.argmin(costs))])
            hess = _gauss_newton(graph, cand, 1, graph.n, max_iterations, outlier_d2, 1e-9)
            _merge_and_reassociate(graph, cand, params, hess, max_iterations, outlier_d2)
            cand_score = _association_score(graph, cand, params, outlier_d2)
            _LOG.debug("loop closure: %d pairs, turn %.1f deg: score %.1f against %.1f",
                       len(pairs), math.degrees(transform[0]), cand_score, score)
            spent += cand.iterations - st.iterations
            if cand_score < best_score:
                best, best_score = cand, cand_score
        if best is None:
            break
        st, score, closures = best, best_score, closures + 1
    st.iterations = base + spent  # every candidate's solves
    return st, score, closures
