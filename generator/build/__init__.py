"""The build stage: compile generated C, cache it, and bind every registry function with ctypes.

- :mod:`~generator.build.compile`: the compiler, its strict flags, the host's fastest flags, the library cache;
- :mod:`~generator.build.cache`: the generation cache (generated C kept by model and generator hash);
- :mod:`~generator.build.binding`: :class:`CModel` and :class:`CIntegrators`, one method per registry entry
  (and its batch form).
"""

from generator.build.binding import (
    CIntegrators,
    CModel,
    c_index,
    check_files_are_for,
    load,
    load_with_integrators,
    stack,
    values,
)
from generator.build.cache import c_sources, compiled, generator_digest
from generator.build.compile import (
    LIBMVEC,
    LIBMVEC_CLANG,
    NATIVE_EXACT,
    STRICT_FLAGS,
    Flags,
    Library,
    cache_dir,
    compile_driver,
    compile_selftest,
    compile_shared,
    fast_flags,
    find_compiler,
    publish_folder,
    run_tool,
)

__all__ = [
    "CIntegrators", "CModel", "Flags", "LIBMVEC", "LIBMVEC_CLANG", "Library", "NATIVE_EXACT", "STRICT_FLAGS", "c_index",
    "c_sources", "cache_dir", "check_files_are_for", "compile_driver", "compile_selftest", "compile_shared",
    "compiled", "fast_flags", "find_compiler", "generator_digest", "load", "load_with_integrators",
    "publish_folder", "run_tool", "stack", "values",
]
