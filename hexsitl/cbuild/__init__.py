"""Compiling hexsitl's C libraries (the simulator step, the env core, FMUs): one build path with a disk cache.

The package, bottom up (each module imports only those above it in this list):

- `hexsitl.cbuild.compiler`: find the C compiler and the processor flags that work.
- `hexsitl.cbuild.cache`: the cache folder, its layout, the per-key lock, `cache_info`.
- `hexsitl.cbuild.library`: cache keys, `build` / `build_library`, `load_library`, `clear_cache`.
- `hexsitl.cbuild.codegen`: C source generated from a CasADi function (imports casadi; not
  imported here, so `from hexsitl import cbuild` stays light).

The names most callers need are re-exported here: ``from hexsitl import cbuild; cbuild.build(...)``.
"""

from hexsitl.cbuild.cache import cache_dir, cache_info
from hexsitl.cbuild.compiler import Compiler, find_compiler, no_compiler_reason
from hexsitl.cbuild.library import (
    STATS,
    BuildStats,
    build,
    build_key,
    build_library,
    clear_cache,
    forget_loaded,
    load_library,
    machine_id,
    require_compiler,
)

__all__ = ["STATS", "BuildStats", "Compiler", "build", "build_key", "build_library", "cache_dir", "cache_info",
           "clear_cache", "find_compiler", "forget_loaded", "load_library", "machine_id", "no_compiler_reason",
           "require_compiler"]
