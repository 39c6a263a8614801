"""A test whose real data is missing skips, naming what is missing; with CI=true it fails (CI has ../shared)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

from tests.conftest import REPO_ROOT


def test_missing_real_data_skips_with_its_name_and_fails_under_ci(tmp_path):
    shutil.copy(REPO_ROOT / "tests" / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_needs_data.py").write_text(
        "import pytest\n\n@pytest.mark.real_data('/nonexistent/drives', 'the test drives')\n"
        "def test_it():\n    pass\n")
    command = [sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", str(tmp_path)]
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    local = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    assert local.returncode == 0 and "the test drives is absent: /nonexistent/drives" in local.stdout
    ci = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, env={**env, "CI": "true"},
                        timeout=120)
    assert ci.returncode != 0 and "CI=true and the test drives is absent" in ci.stdout
