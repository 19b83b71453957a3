"""``mastic bench compile``: start-up time of a typical scene, cold and warm offline cache."""
from __future__ import annotations

import os
import subprocess
import sys

from dem.errors import MasticError

_COMPILE_SNIPPET = """
import time, json, sys
t0 = time.perf_counter()
from app.demo import demo_config
from dem import scenefile
from dem.simulation import Simulation
sc = scenefile.build(scenefile.resolve(demo_config(500, 0.01)))
sim = Simulation(sc.model, sc.settings, sc.regions, sc.record, sc.every)
sim.run(steps=5)
print(json.dumps({"seconds": time.perf_counter() - t0}))
"""


def compile_times(turns: int = 1) -> dict:
    """Start-up of a typical scene (import, compile, 5 steps; s) with a cold and a warm
    offline cache, with Mastic's front-end memo (dem/frontend_cache.py) and without it
    (``MASTIC_FRONTEND_CACHE=0``, the baseline measured in the same call). The two kinds take
    turns ``turns`` times, each in its own cache directory; medians are reported."""
    import json
    import statistics
    import tempfile
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from .progress import bench_progress
    runs: dict = {}
    # a cold start-up costs about three warm ones (7 s against 2.4 s with the memo); each
    # run's own output is captured, off this command's stdout and bar
    costs = [3.0, 1.0] * (2 * int(turns))
    with tempfile.TemporaryDirectory() as tmp, bench_progress("bench compile", costs) as bar:
        for turn in range(int(turns)):
            for memo in ("1", "0"):
                cache = os.path.join(tmp, f"{memo}-{turn}")
                env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache, MASTIC_FRONTEND_CACHE=memo)
                for label in ("cold", "warm"):
                    with bar.run(f"turn {turn + 1}/{turns}, {label} cache, memo {'on' if memo == '1' else 'off'}"):
                        p = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], capture_output=True,
                                           text=True, env=env, cwd=root)
                    line = [l for l in p.stdout.splitlines() if l.startswith("{")]
                    if not line:
                        last = (p.stderr.strip().splitlines() or ["no output"])[-1]
                        raise MasticError(f"bench compile: the start-up run ({label}, memo {memo}) failed: {last}")
                    key = label if memo == "1" else f"{label}_without_memo"
                    runs.setdefault(key, []).append(float(json.loads(line[-1])["seconds"]))
    seconds = {k: statistics.median(v) for k, v in runs.items()}
    ratio = {k: seconds[f"{k}_without_memo"] / seconds[k] for k in ("cold", "warm")}
    return {"benchmark": "compile", "seconds": seconds, "runs": runs, "speedup_of_memo": ratio}
