"""A cheap synthetic protocol for the sweep tests (pure numpy, no Taichi).

``[synthetic]`` keys a, b, c (-), seed, duration (s of sleep: a run long enough to kill
its worker during it) and fail (the run raises). Its figure y = 10 a + b + 0.1 c + 0.01 ε,
ε ~ N(0, 1) drawn from the seed: for a, b, c uniform on [0, 1] the standardised regression
coefficients are c_i / √(Σ c_j²) (0.995, 0.0995, 0.00995) and Sobol's first-order indices
c_i² / Σ c_j² (0.990, 0.0099, 0.000099), up to the noise's share. ``ENTRY`` is its
``app.protocol_run.PROTOCOLS`` entry; the tests register it there (it is for tests only).
"""
from __future__ import annotations

import time

import numpy as np

from dem.errors import ConfigError
from dem.scenefile import Key, validate_table
from protocols.base import ProtocolResult

ENTRY = ("sweep_synthetic", "SyntheticDocument", "DEFAULT_CONFIG")
COEFFICIENTS = {"a": 10.0, "b": 1.0, "c": 0.1}
NOISE = 0.01

KEYS = {
    "a": Key("float", 0.5, "-", "first factor"),
    "b": Key("float", 0.5, "-", "second factor"),
    "c": Key("float", 0.5, "-", "third factor"),
    "seed": Key("int", 1, "-", "seed of the noise", min=0),
    "duration": Key("float", 0.0, "s", "sleep before answering", min=0.0),
    "fail": Key("bool", False, "-", "the run raises"),
}

DEFAULT_CONFIG = "[synthetic]\n"


def response(a: float, b: float, c: float, seed: int) -> float:
    """y of the run with these factors and seed."""
    noise = float(np.random.default_rng(seed).standard_normal())
    return COEFFICIENTS["a"] * a + COEFFICIENTS["b"] * b + COEFFICIENTS["c"] * c + NOISE * noise


class SyntheticDocument:
    """The synthetic protocol's config document (``[synthetic]``), validated on construction."""

    def __init__(self, doc: dict, base_dir: str | None = None):
        for k in doc:
            if k != "synthetic":
                raise ConfigError(k, "…", "unknown table; allowed: [synthetic]")
        self.config = validate_table(KEYS, doc.get("synthetic", {}), "synthetic")

    def run(self, progress=None) -> ProtocolResult:
        c = self.config
        if c["duration"] > 0:
            time.sleep(c["duration"])
        if c["fail"]:
            raise ConfigError("synthetic.fail", True, "the synthetic run failed as asked")
        y = response(c["a"], c["b"], c["c"], c["seed"])
        return ProtocolResult("synthetic", dict(c), {"y": y}, run={"wall_time": c["duration"]})
