"""Shared fixtures: one Taichi runtime per session (CPU, f64)."""
import os
import warnings

import pytest

# Each xdist worker keeps an offline kernel cache of its own: two processes sharing one cache
# fight over its file lock ("Lock .../ticache.lock failed" warnings), and the loser compiles in
# memory without storing the kernel, so the next engine pays the compile again. CLI
# subprocesses that a test starts inherit the worker's folder; they never run at the same
# time as their worker's own kernels.
# A folder given in TI_OFFLINE_CACHE_FILE_PATH is the stem: each worker appends its name.
_worker = os.environ.get("PYTEST_XDIST_WORKER")
if _worker:
    _stem = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH") or os.path.join(
        os.path.expanduser("~"), ".cache", "taichi", "ticache-tests")
    os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = f"{_stem.rstrip(os.sep)}-{_worker}"

# as the command line does (dem/__init__.py): no version banner in the test run's output
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
# Taichi imported under pytest's captured sys.stdout buffers kernel prints for it and says so
# at every kernel definition ("Graphical python shell detected", printed when a worker
# exits); no kernel prints, so the buffer is off
os.environ.setdefault("TI_ENABLE_PYBUF", "0")

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    import taichi  # noqa: F401  (import once, outside the warnings-as-errors filter)


@pytest.fixture(scope="session", autouse=True)
def runtime():
    from dem import runtime as rt
    rt.ensure(rt.RuntimeConfig(arch="cpu", precision="f64"))
    yield rt
