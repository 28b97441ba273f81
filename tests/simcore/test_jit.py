"""simcore.jit: a module's numba cache is dropped when a module whose kernels it calls changes."""

from __future__ import annotations

import pytest

from simcore import jit

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


def test_cache_is_dropped_when_a_dependency_changes(tmp_path):
    module, dep = tmp_path / "caller.py", tmp_path / "callee.py"
    module.write_text("x = 1\n")
    dep.write_text("def f(): return 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    files = [cache / "caller.f-1.py311.nbi", cache / "caller.f-1.py311.1.nbc"]
    other = cache / "callee.f-1.py311.nbi"  # another module's cache is left alone
    for f in (*files, other):
        f.write_text("cached")
    jit.drop_stale_cache(str(module), str(dep))  # no stamp yet: dropped, stamp written
    assert not any(f.exists() for f in files) and other.exists()
    for f in files:
        f.write_text("cached")
    jit.drop_stale_cache(str(module), str(dep))  # unchanged dependency: kept
    assert all(f.exists() for f in files)
    dep.write_text("def f(): return 2\n")
    jit.drop_stale_cache(str(module), str(dep))  # changed: dropped again
    assert not any(f.exists() for f in files) and other.exists()
