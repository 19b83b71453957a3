"""Checkpoint files (``Simulation.save_checkpoint``): their format marks and the reader that
checks them before the engine reads the rest; no Taichi, so a command line checks a
``--resume`` file before Taichi starts."""
from __future__ import annotations

from .errors import ConfigError
from .npzfile import read_npz

CHECKPOINT_VERSION = 1
# arrays looked for before the engine reads the rest (a file without them is not a checkpoint)
CHECKPOINT_KEYS = ("meta_version", "meta_step", "meta_time", "meta_dt", "meta_energy0", "meta_fingerprint",
                   "meta_history", "meta_history_columns", "n_pairs", "n_wall_entries")

CHECKPOINT_WANT = "expected a checkpoint.npz written by `mastic run` or Simulation.save_checkpoint"


def read_checkpoint(path: str) -> dict:
    """The arrays of a checkpoint file, its format and version checked (not yet that it is
    of this scene): anything else (a folder, a pickle, not a zip, a truncated file, other
    arrays, another version) is a one-line ConfigError."""
    data = read_npz(path, "checkpoint", "checkpoint", CHECKPOINT_WANT)
    missing = [k for k in CHECKPOINT_KEYS if k not in data]
    if missing:
        raise ConfigError("checkpoint", str(path), f"not a Mastic checkpoint (no {missing[0]}); {CHECKPOINT_WANT}")
    try:
        version = int(data["meta_version"])
    except (TypeError, ValueError):
        version = None
    if version != CHECKPOINT_VERSION:
        age = "an older" if isinstance(version, int) and version < CHECKPOINT_VERSION else "another"
        raise ConfigError("checkpoint", str(path), f"checkpoint version is {version}, written by {age} Mastic; "
                          f"this Mastic reads version {CHECKPOINT_VERSION} (rerun the scene)")
    return data
