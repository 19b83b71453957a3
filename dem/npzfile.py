"""Reading the .npz files Mastic writes (checkpoints, specimens) safely: never unpickling
(a file could run code), and anything that is not such a file (a folder, a missing file,
a pickle, a bare .npy, a truncated or damaged zip, an object array) is one ConfigError line
naming the file. The readers then check their own format and version."""
from __future__ import annotations

import os

import numpy as np

from .errors import ConfigError


def read_npz(path, key: str, what: str, want: str) -> dict[str, np.ndarray]:
    """Every array of the .npz file ``path``, read in full. ``key``: the config key or
    argument the file was given by; ``what``: the kind of file ("checkpoint"); ``want``:
    what is expected instead, for the error line."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ConfigError(key, path, ("is a folder" if os.path.isdir(path) else "no such file") + f"; {want}")
    try:
        # our own handle: np.load leaks its own when the file is not a zip
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except OSError as exc:
        raise ConfigError(key, path, f"cannot be read ({exc.strerror or exc})") from None
    except Exception:      # a pickle, a bare .npy, a truncated or broken zip, an object array inside
        raise ConfigError(key, path, f"not a Mastic {what} (damaged, truncated or another format); {want}") from None
