"""One progress bar on stderr for a whole benchmark: which case and run, and the ETA.

A benchmark lists the relative cost of its runs up front, so tqdm's ETA follows the work
done rather than the runs counted (a run at 1 000 000 balls costs fifty of 20 000). The bar
is updated only between runs, never inside a timed one.
"""
from __future__ import annotations

import contextlib
import sys


class BenchProgress:
    """A tqdm bar on stderr over runs of the given relative ``costs`` (in the order run)."""

    def __init__(self, name: str, costs):
        from tqdm import tqdm
        self.costs = [float(c) for c in costs]
        self.done = 0
        self.bar = tqdm(total=sum(self.costs), desc=name, file=sys.stderr, mininterval=0.5, dynamic_ncols=True,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}{postfix}]")

    @contextlib.contextmanager
    def run(self, label: str):
        """Show the case ``label`` as run k/N while the block runs; count its cost when it ends."""
        self.bar.set_postfix_str(f"run {self.done + 1}/{len(self.costs)}: {label}", refresh=True)
        yield
        self.bar.update(self.costs[self.done] if self.done < len(self.costs) else 0.0)
        self.done += 1


@contextlib.contextmanager
def bench_progress(name: str, costs):
    """Yield a ``BenchProgress`` for runs of relative ``costs``; the bar closes on exit."""
    p = BenchProgress(name, costs)
    try:
        yield p
    finally:
        p.bar.set_postfix_str(f"{p.done}/{len(p.costs)} runs", refresh=False)
        p.bar.close()


class _Quiet:
    """A ``BenchProgress`` that shows nothing (a caller without a bar of its own)."""

    @staticmethod
    def run(label: str):
        return contextlib.nullcontext()


QUIET = _Quiet()
