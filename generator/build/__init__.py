"""The build stage: compile generated C, cache it, and bind every registry function with ctypes.

- :mod:`~generator.build.compile`: the compiler, its strict flags, the library cache;
- :mod:`~generator.build.cache`: the generation cache (generated C kept by model and generator hash);
- :mod:`~generator.build.binding`: :class:`CModel` and :class:`CIntegrators`, one method per registry entry.
"""

from generator.build.binding import (
    CIntegrators,
    CModel,
    c_index,
    check_files_are_for,
    load,
    load_with_integrators,
    values,
)
from generator.build.cache import c_sources, compiled, generator_digest
from generator.build.compile import (
    STRICT_FLAGS,
    cache_dir,
    compile_driver,
    compile_selftest,
    compile_shared,
    find_compiler,
    publish_folder,
)

__all__ = [
    "CIntegrators", "CModel", "STRICT_FLAGS", "c_index", "c_sources", "cache_dir", "check_files_are_for",
    "compile_driver", "compile_selftest", "compile_shared", "compiled", "find_compiler", "generator_digest", "load",
    "load_with_integrators", "publish_folder", "values",
]
