"""SLAMParams: documented defaults, presets, validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from acslam_gym.slam import SLAMParams, p0_from_mahalanobis
from acslam_gym.slam.params import DEFAULT_GATE_D2


def test_defaults_are_the_documented_paper_values():
    p = SLAMParams()
    assert (p.n_particles, p.m_min, p.m_max) == (16, 10, 20)
    assert p.var_dx == p.var_dy == 1e-5  # 0.1 px^2 with 1 px = 1 cm
    assert p.var_dtheta == 1.2e-5
    assert p.var_range == 1e-4 and p.var_bearing == pytest.approx(math.radians(1.0) ** 2)
    assert p.max_range == 1.10 and p.fov == pytest.approx(math.pi)
    assert not p.known_correspondence
    np.testing.assert_allclose(p.measurement_noise, np.diag([1e-4, math.radians(1.0) ** 2]))
    np.testing.assert_allclose(p.motion_variances, [1e-5, 1e-5, 1.2e-5])
    assert SLAMParams.paper() == p
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.n_particles = 3  # type: ignore[misc]


def test_p0_is_the_eq5_likelihood_at_the_gate():
    p = SLAMParams()
    d2 = DEFAULT_GATE_D2
    expected = math.exp(-0.5 * d2) / math.sqrt(np.linalg.det(2 * math.pi * p.measurement_noise))
    assert p.p0 == pytest.approx(expected)
    assert p.log_p0 == pytest.approx(math.log(expected))
    assert p0_from_mahalanobis(0.0, 1.0, 1.0) == pytest.approx(1.0 / (2.0 * math.pi))


def test_presets():
    nf = SLAMParams.noise_free()
    assert nf.var_dx == nf.var_dy == nf.var_dtheta == 0.0
    assert nf.var_range > 0 and nf.var_bearing > 0
    assert nf.p0 == pytest.approx(p0_from_mahalanobis(DEFAULT_GATE_D2, nf.var_range,
                                                      nf.var_bearing))
    assert SLAMParams.paper(n_particles=30).n_particles == 30
    assert SLAMParams.noise_free(known_correspondence=True).known_correspondence
    mr = SLAMParams.mrclam()
    assert mr.max_range > 1.1
    assert (mr.n_particles, mr.m_min, mr.m_max) == (64, 40, 80)
    # the measured camera noise and an odometry motion model (none when standing still)
    assert mr.var_range == pytest.approx(0.11**2) and mr.scaled_motion_noise
    assert mr.motion_variances.tolist() == [0.0, 0.0, 0.0] and mr.var_dtheta_per_m > 0
    assert not SLAMParams.paper().scaled_motion_noise
    # ACSLAM's association pose term: off for the paper's reading, on for MRCLAM logs
    assert mr.acslam_association_pose_term
    assert not SLAMParams.paper().acslam_association_pose_term
    assert not SLAMParams.noise_free().acslam_association_pose_term


@pytest.mark.parametrize(
    ("field", "value"),
    [("n_particles", 0), ("m_min", 0), ("var_dx", -1e-5), ("var_range", 0.0),
     ("var_bearing", float("nan")), ("p0", 0.0), ("max_range", -1.0), ("fov", 7.0),
     ("resample_ess_ratio", 1.5), ("grid_cell", 0.0), ("n_particles", 2.5),
     ("gate_probability", 1.0), ("gate_probability", 0.0), ("new_landmark_d2", 5.0),
     ("new_landmark_d2", float("inf")), ("existence_hit", float("nan")),
     ("existence_miss", 0.0), ("existence_remove", 0.5), ("existence_max", -1.0),
     ("turn_rate_noise_sd", -0.1), ("turn_rate_noise_time_constant_s", float("inf"))],
)
def test_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"SLAMParams.{field} .*got {value!r}"):
        SLAMParams(**{field: value})
    with pytest.raises(ValueError, match="m_min must be <= m_max"):
        SLAMParams(m_min=21)
    with pytest.raises(ValueError, match="turn_rate_noise_time_constant_s must be > 0 s when "
                                         "turn_rate_noise_sd is > 0 \\(0.03\\), got 0.0"):
        SLAMParams(turn_rate_noise_sd=0.03)


def test_association_gate_is_the_chi_square_quantile():
    from acslam_gym.slam.params import chi2_2dof_quantile
    assert chi2_2dof_quantile(0.999) == pytest.approx(13.8155, rel=1e-4)
    assert chi2_2dof_quantile(0.99) == pytest.approx(9.2103, rel=1e-4)
    p = SLAMParams(gate_probability=0.999, new_landmark_d2=20.0)
    assert p.association_d2 == pytest.approx(13.8155, rel=1e-4)
    assert SLAMParams().new_landmark_d2 >= SLAMParams().association_d2
    assert SLAMParams().view_range < SLAMParams().max_range
