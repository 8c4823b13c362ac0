"""Emission: printers produce the math text, jinja2 templates lay out the files.

- :mod:`~generator.emit.base`: the template environment;
- :mod:`~generator.emit.printer`: one small printer per target, straight from the program form;
- :mod:`~generator.emit.c`: ``<name>.h`` and ``<name>.c``;
- :mod:`~generator.emit.integrators`: ``<name>_integrators.h`` and ``.c``;
- :mod:`~generator.emit.selftest`: ``<name>_selftest.c``, the test vectors embedded;
- :mod:`~generator.emit.vectors`: ``<name>_vectors.json``;
- :mod:`~generator.emit.casadi`: ``<name>_casadi.py`` and the ``.casadi`` files;
- :mod:`~generator.emit.numpy`: numpy callables of the program form, for tests.
"""
