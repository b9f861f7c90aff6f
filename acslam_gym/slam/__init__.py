"""The FastSLAM family (FastSLAM 1.0 / 2.0, CESLAM, ACSLAM) in numpy, with recorded logs.

Numpy only (no gymnasium). See :mod:`.filters` for the algorithms, :mod:`.steps` for the
equations, :mod:`.particles` for the particle-set layout, :mod:`.log` for the log format and
:mod:`.mrclam` / :mod:`.replay` for the UTIAS MRCLAM dataset.
"""

from .filters import ACSLAM, CESLAM, FILTERS, FastSLAM1, FastSLAM2, SLAMFilter, make_filter
from .params import SLAMParams, p0_from_mahalanobis
from .particles import ParticleSet

__all__ = [
    "ACSLAM",
    "CESLAM",
    "FILTERS",
    "FastSLAM1",
    "FastSLAM2",
    "ParticleSet",
    "SLAMFilter",
    "SLAMParams",
    "make_filter",
    "p0_from_mahalanobis",
]
