"""Keep numba's on-disk cache of the ctrqp kernels consistent with their sources.

numba (0.68) keys a cached function on the source of its own file only, yet the kernels
call, and inline, numba functions of other files: after an edit of, say,
``ctrqp/mechanics/fused.py``, the cached callers in ``ctrqp/mechanics/core.py`` would go on
running the old code, silently (a test shows it on a two-file package). :func:`refresh`,
run when ctrqp is imported, hashes every ctrqp source file that defines numba functions
and, where the hash differs from the one stamped next to the cache, deletes ctrqp's cache
files, so that every kernel compiles afresh (a few minutes) on its first call. Importing
this module runs it: ``ctrqp/__init__.py`` imports it before anything that loads a kernel.

This covers the caches numba keeps in the package's ``__pycache__`` folders (a source
checkout or an editable install); with ``NUMBA_CACHE_DIR`` set, clear that folder after an
edit of a kernel.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path

__all__ = ["ROOT", "STAMP_NAME", "kernel_sources", "refresh", "sources_digest"]

ROOT = Path(__file__).resolve().parent
"""The ctrqp package folder."""

STAMP_NAME = "kernels.sha256"
"""The file, in the root's ``__pycache__``, that holds the digest the cache was built from."""

MARK = b"@njit"
"""What marks a source file that defines numba functions."""


def _kernel_files(root: Path) -> Iterator[tuple[Path, bytes]]:
    """``(path, contents)`` of every source file under ``root`` that defines numba
    functions, sorted by path; each file is read once."""
    for path in sorted(root.rglob("*.py")):
        if "__pycache__" not in path.parts and MARK in (data := path.read_bytes()):
            yield path, data


def kernel_sources(root: Path = ROOT) -> list[Path]:
    """The source files under ``root`` that define numba functions, sorted."""
    return [path for path, _ in _kernel_files(root)]


def sources_digest(root: Path = ROOT) -> str:
    """SHA-256 over the relative paths and contents of :func:`kernel_sources`."""
    h = hashlib.sha256()
    for path, data in _kernel_files(root):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(data)
    return h.hexdigest()


def refresh(root: Path = ROOT) -> bool:
    """Delete the numba cache files under ``root`` (``*.nbi``, ``*.nbc`` in its
    ``__pycache__`` folders) unless they were built from the kernel sources as they are now
    (the stamp), then stamp the current digest; whether they were deleted. Does nothing
    where the folders cannot be written (an installed, read-only package: numba then caches
    elsewhere and its sources are not edited)."""
    stamp = root / "__pycache__" / STAMP_NAME
    try:
        digest = sources_digest(root)
        if stamp.is_file() and stamp.read_text(encoding="utf-8") == digest:
            return False
        for pattern in ("*.nbi", "*.nbc"):
            for cached in root.rglob(pattern):
                if cached.parent.name == "__pycache__":
                    cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest, encoding="utf-8")
    except OSError:
        return False
    return True


refresh()
