"""Shared fixtures: the chutelab command and the bundled samples, as ctest sets them."""
import os
import pathlib
import subprocess

import pytest


@pytest.fixture(scope="session")
def exe():
    path = os.environ.get("CHUTELAB_EXE")
    if not path:
        pytest.fail("CHUTELAB_EXE is not set (ctest sets it; see python/CMakeLists.txt)")
    return path


@pytest.fixture(scope="session")
def samples():
    root = os.environ.get("CHUTELAB_SOURCE_DIR")
    if not root:
        pytest.fail("CHUTELAB_SOURCE_DIR is not set (ctest sets it)")
    return pathlib.Path(root) / "data_samples"


def run_command(exe, *args):
    """Runs the chutelab command; returns (exit code, stderr)."""
    done = subprocess.run([exe, *map(str, args)], capture_output=True, text=True)
    return done.returncode, done.stderr


def run(*args):
    """The command ($CHUTELAB_EXE); returns its stderr (it must succeed)."""
    code, stderr = run_command(os.environ["CHUTELAB_EXE"], *args)
    assert code == 0, stderr
    return stderr


def refused(*args):
    """The command's one-line error, without the 'chutelab: error: ' prefix (exit 2)."""
    code, stderr = run_command(os.environ["CHUTELAB_EXE"], *args)
    assert code == 2, stderr
    return stderr.strip().splitlines()[-1].removeprefix("chutelab: error: ")
