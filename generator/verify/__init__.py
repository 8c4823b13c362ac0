"""``spacegen verify``: every implementation of the generated functions against the numeric
reference, on seeded states.

Implementations (columns): the generated C (compiled, called through
:mod:`generator.build.binding`), the CasADi functions of ``<name>_casadi.py``, and, where
installed and asked for, Pinocchio (the functions of :data:`PINOCCHIO`) and biorbd (those of
:data:`BIORBD`: ``trunk_acc`` through ForwardDynamicsFreeFloatingBase on the exported bioMod).  The
states are :func:`generator.vectors.seeded_cases`; each cell is the worst relative error
(:func:`generator.vectors.errors`) of one function in one implementation, and fails above
the function's tolerance (:data:`generator.vectors.TOLERANCE`; :data:`EXTERNAL_TOL` for the
libraries, whose algorithms differ).  The self-test program ``<name>_selftest.c``, where
present, is compiled and run as well.

- :mod:`~generator.verify.run`: :func:`verify`, the driver, and :func:`check_options`;
- :mod:`~generator.verify.implementations`: each implementation as a :data:`Call`;
- :mod:`~generator.verify.report`: :class:`Cell` and :class:`Report`, and the failures as text;
- :mod:`~generator.verify.selftest`: :func:`run_selftest`, the self-test program;
- :mod:`~generator.verify.folder`: :func:`read_generated`, a folder of generated files, and its checks.
"""

from generator.verify.folder import check_model_hash, check_real_types, read_generated
from generator.verify.implementations import (
    BIORBD,
    EXTERNAL_TOL,
    LEFT_OUT,
    LIBRARIES,
    PINOCCHIO,
    WHY_LEFT_OUT,
    Call,
    Outputs,
)
from generator.verify.report import Cell, Report
from generator.verify.run import MAX_STATES, check_options, verify
from generator.verify.selftest import SELFTEST_TIMEOUT, TIMED_OUT, run_selftest

__all__ = [
    "BIORBD", "Call", "Cell", "EXTERNAL_TOL", "LEFT_OUT", "LIBRARIES", "MAX_STATES", "Outputs", "PINOCCHIO",
    "Report", "SELFTEST_TIMEOUT", "TIMED_OUT", "WHY_LEFT_OUT", "check_model_hash", "check_options",
    "check_real_types", "read_generated", "run_selftest", "verify",
]
