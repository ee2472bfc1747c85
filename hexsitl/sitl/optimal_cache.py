"""Moved: the optimal pilot's disk cache is now hexsitl's one cache of optima, `hexsitl.optimal.cache`.

Nothing in hexsitl imports this module. It stays only so that pyproject's mypy module list
(which names it) still resolves; delete it together with that entry.
"""

from hexsitl.optimal.cache import cache_root, load_arrays, store_arrays

__all__ = ["cache_root", "load_arrays", "store_arrays"]
