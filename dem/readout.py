"""Contacts from the engine's tables (numpy only, no Taichi).

``Engine.tables()`` copies the few arrays a contact list is made of, in the engine's
storage order; ``contacts(tables)`` turns them into the contact list of
``Simulation.snapshot``: one implementation, used eagerly by the engine and the
simulation, and lazily (``LazyContacts``) by the viewer, whose simulation thread then
only copies arrays and leaves the arithmetic to the viewer thread.
"""
from __future__ import annotations

import threading
from collections.abc import Mapping

import numpy as np


def contacts(t: dict) -> dict[str, np.ndarray]:
    """Active contacts from the storage-order tables ``t`` (``Engine.tables``).

    i, j: scene ball indices (j = −1 − wall index for a ball–wall contact); force: on ball i
    (N); point: contact point (m); normal: unit vector from i towards j. Ball pairs come
    first, then wall contacts, then intact bonds (force on ball i at the bond centre); a
    pair replaced by an intact contact bond or Burgers link is listed once, as the bond."""
    pos, rad, ids = t["pos"], t["radius"], t["ball_id"]
    n = len(pos)
    j = t["nbr"].astype(np.intp)
    i = np.repeat(np.arange(n), np.diff(t["row_start"]))
    d = np.take(pos, j, axis=0)
    d -= np.take(pos, i, axis=0)
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    delta = np.take(rad, i) + np.take(rad, j) - dist
    on = (delta > 0) & (dist > 0)
    force = t["pair_force"]
    link = t.get("pair_link")
    if not on.all():
        i, j, d, dist, delta, force = i[on], j[on], d[on], dist[on], delta[on], force[on]
        link = None if link is None else link[on]
    d /= dist[:, None]
    point = (np.take(rad, i) - 0.5 * delta)[:, None] * d
    point += np.take(pos, i, axis=0)
    out = {"i": np.take(ids, i), "j": np.take(ids, j), "force": force, "point": point, "normal": d}
    if link is not None:
        # the pair's ordinary contact is not acting while its bond is intact
        keep = ~((link >= 0) & (t["bond_status"][np.maximum(link, 0)] == 0))
        out = {k: v[keep] for k, v in out.items()}
    parts = [out]
    if t.get("n_wall_entries"):
        wi = np.repeat(np.arange(n), np.diff(t["wrow_start"]))
        wf, wb, wg = t["went_force"], t["went_branch"], t["went_wall"]
        act = np.any(wf != 0.0, axis=1)
        wb, wia = wb[act], wi[act]
        bl = np.sqrt(np.einsum("ij,ij->i", wb, wb))
        parts.append({"i": np.take(ids, wia), "j": -1 - wg[act], "force": wf[act], "point": pos[wia] + wb,
                      "normal": wb / np.maximum(bl, 1e-300)[:, None]})
    bd = t.get("bonds")
    if bd is not None:
        sel = bd["state"] == 0
        pi, pj = bd["i"][sel], bd["j"][sel]
        slot = t["slot_of"]
        b = pos[slot[pj]] - pos[slot[pi]]
        nrm = b / np.maximum(np.linalg.norm(b, axis=1), 1e-300)[:, None]
        parts.append({"i": pi, "j": pj, "force": bd["force"][sel], "point": bd["position"][sel], "normal": nrm})
    if len(parts) == 1:
        return out
    return {k: np.concatenate([p[k].astype(out[k].dtype, copy=False) for p in parts]) for k in out}


class LazyContacts(Mapping):
    """``contacts(tables)`` computed on first access (thread-safe), so the thread that
    copied the tables does not pay for the arithmetic."""

    def __init__(self, tables: dict):
        self._tables = tables
        self._data: dict | None = None
        self._lock = threading.Lock()

    def _get(self) -> dict:
        if self._data is None:
            with self._lock:
                if self._data is None:
                    self._data = contacts(self._tables)
                    self._tables = None
        return self._data

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())
