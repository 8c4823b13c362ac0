"""spacegen: symbolic code generation for chains of rigid bodies, 4x4 matrix method.

The package is laid out as the pipeline, in layers; each layer imports only the
layers below it (the import-linter contract in pyproject.toml, and
tests/test_package.py, which also refuses import cycles through imports inside
functions).  From the top:

1. :mod:`generator.cli`: the command line, one module per subcommand;
2. :mod:`generator.studies`, :mod:`generator.animate`, :mod:`generator.verify`
   (independent of each other): studies of flights on Dask; animations of flights;
   every implementation of the generated functions against the numeric reference;
3. :mod:`generator.analysis`, :mod:`generator.interop`, :mod:`generator.simulate`
   (independent of each other): kinematic analysis of measured motion; model
   import and export, biorbd and Pinocchio; flights through the generated integrators;
4. :mod:`generator.build`: compiling and caching the C, the ctypes bindings;
5. :mod:`generator.pipeline`: model -> expand -> simplify -> emit;
6. :mod:`generator.emit`: the C, CasADi and numpy targets (templates in ``templates/``);
7. :mod:`generator.symbolic`: the symbolic expansion and simplification;
8. :mod:`generator.vectors`: the test vectors of every generated function and their
   error measure;
9. :mod:`generator.reference`, :mod:`generator.reference_integrators` (independent of
   each other): the numpy reference (docs/math.md, literally) and that of the integrators;
10. :mod:`generator.model`: the model type, its file format and validation, trees, locking;
11. :mod:`generator.rotations`: poses and angle conventions as numbers;
12. :mod:`generator.algebra`, :mod:`generator.registry`, :mod:`generator.fileio`,
    :mod:`generator.tables`, :mod:`generator.plotting` (independent of each other): the
    4x4 algebra, the registry of generated functions, writing outputs, reading tables,
    figures as image bytes;
13. :mod:`generator.errors`.
"""

__version__ = "0.1.0"
