"""The kernel cache: marked at import, caches of other core versions pruned when unused."""
import os
import time
from pathlib import Path

import pytest

from energy_aware_controller.control import jit

pytestmark = pytest.mark.core


def test_unused_caches_of_other_versions_are_pruned_and_used_ones_kept(tmp_path, monkeypatch):
    current = tmp_path / "kernels-current"
    current.mkdir()
    old = tmp_path / "kernels-old"
    old.mkdir()
    (old / "tick.nbi").write_text("x")
    (old / jit.LAST_USED_FILE).touch()
    month_ago = time.time() - 30 * 24 * 3600
    os.utime(old / jit.LAST_USED_FILE, (month_ago, month_ago))
    recent = tmp_path / "kernels-other-checkout"
    recent.mkdir()
    (recent / jit.LAST_USED_FILE).touch()  # another checkout imported it just now
    unmarked_old = tmp_path / "kernels-unmarked"
    unmarked_old.mkdir()
    os.utime(unmarked_old, (month_ago, month_ago))
    not_a_cache = tmp_path / "something-else"
    not_a_cache.mkdir()
    os.utime(not_a_cache, (month_ago, month_ago))
    monkeypatch.setattr(jit, "_CACHE_DIR", str(current))

    removed = jit.prune_unused_caches()

    assert sorted(removed) == sorted([old, unmarked_old])
    assert current.exists() and recent.exists() and not_a_cache.exists()
    assert not old.exists() and not unmarked_old.exists()


def test_import_marks_the_current_cache_used(tmp_path):
    """A fresh interpreter that imports the core touches its cache's marker (the test
    does not call mark_cache_used itself)."""
    import subprocess
    import sys

    env = {**os.environ, "EAC_KERNEL_CACHE_DIR": str(tmp_path)}
    before = time.time()
    out = subprocess.run([sys.executable, "-c", "from energy_aware_controller.control import jit; "
                          "print(jit.kernel_cache_dir())"], env=env, capture_output=True, text=True, timeout=120,
                         check=True).stdout.strip()
    marker = Path(out) / jit.LAST_USED_FILE
    assert Path(out).parent == tmp_path
    assert marker.is_file() and marker.stat().st_mtime >= before - 1.0
