"""The set-up (tools/bootstrap.py): early, named failures and a half-built venv detected."""

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def bootstrap(monkeypatch, tmp_path):
    """The bootstrap module pointed at a throw-away venv location."""
    spec = importlib.util.spec_from_file_location("bootstrap", REPO / "tools" / "bootstrap.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    venv = tmp_path / "venv"
    monkeypatch.setattr(module, "VENV", venv)
    monkeypatch.setattr(module, "STAMPS", venv / ".zvshape-stamps")
    monkeypatch.setattr(module, "PY", venv / "bin" / "python")
    monkeypatch.setattr(module, "BUILD", tmp_path / "build")
    return module


def _run_bootstrap(tmp_path, path_dirs, extra_env=None):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "_ROS_WHEELS"))}
    env.update({"PATH": os.pathsep.join(map(str, path_dirs)),
                "ZVSHAPE_VENV": str(tmp_path / "venv"), **(extra_env or {})})
    return subprocess.run([sys.executable, str(REPO / "tools" / "bootstrap.py")], env=env,
                          capture_output=True, text=True, timeout=600)


def test_missing_cmake_and_compilers_are_named_before_anything_is_installed(tmp_path):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in ("make",):  # a PATH with make but no cmake and no compilers
        if shutil.which(tool):
            (bindir / tool).symlink_to(shutil.which(tool))
    proc = _run_bootstrap(tmp_path, [bindir])
    assert proc.returncode == 1
    assert "setup step 'tools' failed" in proc.stderr
    assert "cmake" in proc.stderr and "C compiler" in proc.stderr and "C++ compiler" in proc.stderr
    assert "apt-get install cmake build-essential" in proc.stderr
    assert not (tmp_path / "venv").exists()


@pytest.mark.slow
def test_no_route_to_the_package_index_is_named(tmp_path):
    # a closed port on loopback stands in for a registry that cannot be reached
    proc = _run_bootstrap(tmp_path, os.environ["PATH"].split(os.pathsep),
                          {"PIP_INDEX_URL": "http://127.0.0.1:9/simple", "PIP_NO_CACHE_DIR": "1",
                           "PIP_RETRIES": "0", "PIP_TIMEOUT": "5"})
    assert proc.returncode == 1
    assert "setup step 'deps' failed" in proc.stderr
    assert "could not reach the package index" in proc.stderr
    assert "PIP_INDEX_URL" in proc.stderr


@pytest.mark.slow
def test_a_venv_whose_python_is_broken_is_rebuilt(bootstrap):
    (bootstrap.VENV / "bin").mkdir(parents=True)
    bootstrap.PY.write_text("#!/bin/sh\nexit 1\n")
    bootstrap.PY.chmod(0o755)
    assert not bootstrap.venv_python_works()
    bootstrap.step_venv()   # detects it, removes it, creates a new one
    assert bootstrap.venv_python_works()


def test_a_half_built_venv_is_detected(bootstrap):
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(bootstrap.VENV)],
                   check=True)
    ok, why = bootstrap.imports_ok()
    assert not ok and "No module named" in why


def test_stamps_skip_a_step_only_while_its_inputs_are_unchanged(bootstrap, tmp_path):
    f = tmp_path / "input.txt"
    f.write_text("one")
    key = bootstrap.digest(f)
    bootstrap.mark("step", key)
    assert bootstrap.done("step", key)
    f.write_text("two")
    assert not bootstrap.done("step", bootstrap.digest(f))
