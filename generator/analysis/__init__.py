"""Kinematic analysis of measured motion: the instantaneous screw axis, joint-model tests
and the acceleration centre (see :mod:`generator.analysis.core` and docs/analysis.md)."""

from generator.analysis.core import *  # noqa: F403
from generator.analysis.core import __all__  # noqa: F401
