"""Test vectors of every generated function, computed by the numeric reference.

For each entry of :mod:`generator.registry`, seeded cases at each of :data:`SCALES`
(the neutral pose, then small, unit and large joint motion, trunk twist and position,
parameter spread and step), plus a few edge cases: a bad body index, a refused
acceleration centre, a bad method.  Every case holds the entry's inputs in C order and
the outputs the reference computes for them, never the generated code's.

- :mod:`~generator.vectors.cases`: the scales, the inputs and the cases (:func:`make`);
- :mod:`~generator.vectors.expected`: the outputs from the reference (:func:`expected`),
  and per function what its cases need of it (:data:`REFERENCES`);
- :mod:`~generator.vectors.measure`: the parts of each output, :func:`errors` and the
  tolerances.

They feed ``<name>_selftest.c`` (:mod:`generator.emit.selftest`), ``<name>_vectors.json``
(:mod:`generator.emit.vectors`) and ``spacegen verify`` (:mod:`generator.verify`).
"""

from generator.vectors.cases import (
    DIGITS,
    EDGE,
    FORMAT,
    NSTEPS,
    SCALE_NAMES,
    SCALES,
    SEED,
    STATES_PER_SCALE,
    Case,
    Scale,
    Vectors,
    entry_cases,
    make,
    seeded_cases,
)
from generator.vectors.expected import COND_LIMIT, MARGIN, REFERENCES, expected
from generator.vectors.measure import (
    COND_FACTOR,
    DOUBLE_TOL,
    EPS,
    FLOOR,
    TOLERANCE,
    checked_outputs,
    errors,
    part_ids,
    tolerance,
)

__all__ = [
    "COND_FACTOR", "COND_LIMIT", "DIGITS", "DOUBLE_TOL", "EDGE", "EPS", "FLOOR", "FORMAT", "MARGIN", "NSTEPS",
    "REFERENCES", "SCALES", "SCALE_NAMES", "SEED", "STATES_PER_SCALE", "TOLERANCE", "Case", "Scale", "Vectors",
    "checked_outputs", "entry_cases", "errors", "expected", "make", "part_ids", "seeded_cases", "tolerance",
]
