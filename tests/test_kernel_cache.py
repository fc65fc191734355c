"""The numba cache of the kernels follows their sources (:mod:`ctrqp.kernel_cache`)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ctrqp import kernel_cache

CALLEE = "from numba import njit\n\n@njit(cache=True)\ndef g(x):\n    return x + {}\n"
CALLER = ("from numba import njit\n\nfrom pkg.callee import g\n\n@njit(cache=True)\n"
          "def f(x):\n    return 2.0 * g(x)\n")


def _write(root: Path, name: str, text: str) -> None:
    (root / name).write_text(text, encoding="utf-8")


def test_refresh_deletes_the_cache_files_only_when_a_kernel_source_changed(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    _write(pkg, "kernels.py", CALLEE.format("1.0"))
    _write(pkg, "plain.py", "X = 1\n")
    cached = [pkg / "__pycache__" / "kernels.g-3.py311.nbi",
              pkg / "__pycache__" / "kernels.g-3.py311.1.nbc",
              pkg / "sub" / "__pycache__" / "other.h-1.py311.nbi"]

    def fill():
        for path in cached:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"x")

    assert kernel_cache.kernel_sources(pkg) == [pkg / "kernels.py"]
    fill()
    assert kernel_cache.refresh(pkg)  # no stamp yet: built from unknown sources
    assert not any(p.exists() for p in cached)
    assert (pkg / "__pycache__" / kernel_cache.STAMP_NAME).read_text() == \
        kernel_cache.sources_digest(pkg)
    fill()
    assert not kernel_cache.refresh(pkg)  # the same sources: the cache is kept
    _write(pkg, "plain.py", "X = 2\n")  # no numba function in it
    assert not kernel_cache.refresh(pkg) and all(p.exists() for p in cached)
    _write(pkg, "kernels.py", CALLEE.format("2.0"))
    assert kernel_cache.refresh(pkg) and not any(p.exists() for p in cached)
    assert not kernel_cache.refresh(pkg)


def test_an_edited_callee_reaches_its_cached_caller_after_a_refresh(tmp_path):
    """numba keys a cached function on its own file: the caller in another file keeps the
    callee it was compiled with until the cache is refreshed."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    _write(pkg, "__init__.py", "")
    _write(pkg, "callee.py", CALLEE.format("1.0"))
    _write(pkg, "caller.py", CALLER)

    def run() -> float:
        code = "import pkg.caller as c; print(c.f(1.0))"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             cwd=tmp_path, timeout=300, check=True)
        return float(out.stdout.strip())

    assert run() == 4.0  # compiled and cached
    _write(pkg, "callee.py", CALLEE.format("2.0"))
    assert run() == 4.0  # the cached caller still runs the old callee (numba 0.59-0.69)
    assert kernel_cache.refresh(pkg)
    assert run() == 6.0
