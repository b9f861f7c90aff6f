"""The FastSLAM family (FastSLAM 1.0 / 2.0, CESLAM, ACSLAM) as compiled kernels, with logs.

No gymnasium here. :mod:`.filters` has the four algorithms, :mod:`.kernels` their step as
numba kernels named after the paper's equations, :mod:`.reference` the same filters written
per particle in matrix form (the tests' oracle), :mod:`.particles` the particle-set layout,
:mod:`.grid` the spatial index of the gated filters, :mod:`.log` the log format,
:mod:`.mrclam` the UTIAS MRCLAM loader and :mod:`.replay` the replay behind
``acslam replay``.
"""

from .filters import ACSLAM, CESLAM, FILTERS, FastSLAM1, FastSLAM2, SLAMFilter, make_filter
from .log import RunResult, SLAMLog, odometry_from_controls, position_rmse, run_filter_on_log
from .mrclam import load_mrclam, load_mrclam_log, mrclam_to_log
from .params import SLAMParams, p0_from_mahalanobis
from .particles import ParticleSet

__all__ = [
    "ACSLAM",
    "CESLAM",
    "FILTERS",
    "FastSLAM1",
    "FastSLAM2",
    "ParticleSet",
    "RunResult",
    "SLAMFilter",
    "SLAMLog",
    "SLAMParams",
    "load_mrclam",
    "load_mrclam_log",
    "make_filter",
    "mrclam_to_log",
    "odometry_from_controls",
    "p0_from_mahalanobis",
    "position_rmse",
    "run_filter_on_log",
]
