"""colcon build + colcon test of both packages in a scratch workspace (issue 11 §4b).

Runs ``tools/colcon_check.py`` (also ``make colcon-check``): colcon from PyPI in a
throwaway venv with the pinned dependencies (pip's cache; no network beyond the package
index), the packages copied side by side into ``ws/src``, built into an isolated install
and tested through colcon's pytest step (the make test-fast set). Marked slow: on an
idle machine minutes; beside five other test runs on 2 cores the interface build alone
took 15 min.
"""

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
@pytest.mark.timeout(7200)
def test_colcon_builds_and_tests_both_packages_in_a_scratch_workspace(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "colcon_check.py"),
                           "--scratch", str(tmp_path / "scratch")],
                          capture_output=True, text=True, timeout=7000)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "both packages built and tested with colcon: OK" in out
    ws = tmp_path / "scratch" / "ws"
    assert (ws / "install" / "zvshape_interfaces" / "share" / "zvshape_interfaces" /
            "package.xml").is_file()
    assert list((ws / "install" / "zvshape_ros" / "lib" / "zvshape_ros").glob("shaper"))
    # colcon's pytest step ran the package's tests and wrote its result
    assert (ws / "build" / "zvshape_ros" / "pytest.xml").is_file()
    assert re.search(r"Summary: [1-9]\d* tests, 0 errors, 0 failures", out), out[-2000:]
