"""Mix volumetrics (Marshall / Superpave, as JTG E20) and the volume fractions of a DEM specimen.

Specific gravities G are densities over the density of water (1000 kg/m³). With Pb and
Ps = 100 − Pb the binder and aggregate contents (percent by mass of the mix), Gb the binder's,
Gsb and Gse the aggregate's bulk and effective specific gravities:

    Gmm = 100 / (Ps/Gse + Pb/Gb)            theoretical maximum specific gravity
    Gmb = Gmm (1 − VV/100)                  bulk specific gravity at the target air voids VV
    VV  = 100 (1 − Gmb/Gmm)                 air voids, % of the total volume
    VMA = 100 (1 − Gmb Ps / (100 Gsb))      voids in the mineral aggregate, %
    VFA = 100 (VMA − VV) / VMA              voids filled with asphalt, %

A DEM specimen with a cut size d_c models only the aggregate retained above d_c as particles
(Pc, 0–1, of the aggregate mass); the finer aggregate and the binder are the mastic. Its
volume fractions (of the specimen's volume) are: aggregate 1 − VMA/100, coarse particles
(1 − VMA/100) Pc, fine aggregate (1 − VMA/100)(1 − Pc), binder VMA/100 − VV/100 (effective
binder; absorbed binder sits inside the aggregate's bulk volume), mastic 1 − coarse − VV/100,
air VV/100. One aggregate density serves every size.

Units: densities kg/m³, volumes m³, masses kg, contents and voids in percent, fractions 0–1.
Infeasible inputs (binder all absorbed by the aggregate, a coarse fraction above what the
stones can pack, ...) are one-line ``ConfigError``s naming the key, the value and the nearest
feasible value. No Taichi here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from dem.errors import ConfigError
from dem.scenefile import Key, validate_table

__all__ = ["WATER_DENSITY", "gmm", "gmb", "air_voids", "vma", "vfa", "Mix", "VolumeFractions", "mix_from_config",
           "specimen_volumetrics",
           "mould_volume", "MIX_KEYS", "MOULD_KEYS"]

WATER_DENSITY = 1000.0   # kg/m³: specific gravity = density / WATER_DENSITY


def gmm(binder_content: float, gse: float, gb: float) -> float:
    """Theoretical maximum specific gravity (-) of a mix with ``binder_content`` Pb (% by mass
    of the mix), aggregate effective specific gravity ``gse`` and binder ``gb`` (-)."""
    ps = 100.0 - binder_content
    return 100.0 / (ps / gse + binder_content / gb)


def gmb(gmm_value: float, air_voids_percent: float) -> float:
    """Bulk specific gravity (-) of the compacted mix at ``air_voids_percent`` VV (%)."""
    return gmm_value * (1.0 - air_voids_percent / 100.0)


def air_voids(gmb_value: float, gmm_value: float) -> float:
    """Air voids VV (% of the total volume) from Gmb and Gmm (-)."""
    return 100.0 * (1.0 - gmb_value / gmm_value)


def vma(gmb_value: float, binder_content: float, gsb: float) -> float:
    """Voids in the mineral aggregate VMA (% of the total volume) from Gmb (-), the binder
    content Pb (% by mass of the mix) and the aggregate bulk specific gravity Gsb (-)."""
    return 100.0 * (1.0 - gmb_value * (100.0 - binder_content) / (100.0 * gsb))


def vfa(vma_percent: float, air_voids_percent: float) -> float:
    """Voids filled with asphalt VFA (% of VMA) from VMA and VV (%)."""
    return 100.0 * (vma_percent - air_voids_percent) / vma_percent


class VolumeFractions(NamedTuple):
    """Fractions (0–1) of a DEM specimen's volume: aggregate (all sizes), coarse (the DEM
    particles, above the cut), fine (aggregate in the mastic), binder (effective), mastic
    (fine + binder) and air; coarse + mastic + air = 1."""
    aggregate: float
    coarse: float
    fine: float
    binder: float
    mastic: float
    air: float


MIX_KEYS = {
    "binder_content_percent": Key("float", 4.8, "%", "Pb: binder content, percent by mass of the mix",
                                  min=0.0, max=100.0),
    "aggregate_density": Key("float", 2700.0, "kg/m³", "bulk density of the aggregate (Gsb × 1000); the DEM "
                             "particles' density", min=0.0, min_open=True),
    "effective_aggregate_density": Key("float", None, "kg/m³", "effective density of the aggregate (Gse × 1000; "
                                       "default: aggregate_density, no binder absorbed)", min=0.0, min_open=True),
    "binder_density": Key("float", 1030.0, "kg/m³", "binder density (Gb × 1000)", min=0.0, min_open=True),
    "air_voids_percent": Key("float", 4.0, "%", "VV: target air voids, percent of the specimen's volume",
                             min=0.0, max=100.0),
}


@dataclass(frozen=True)
class Mix:
    """A mix design: binder content Pb (% by mass of the mix), aggregate bulk density
    (kg/m³, Gsb × 1000), binder density (kg/m³), target air voids VV (% of the volume), and
    optionally the aggregate's effective density (kg/m³, Gse × 1000; default: the bulk
    density, no absorption). The constructor refuses an infeasible mix (``where`` names its
    config table in the errors)."""
    binder_content_percent: float = 4.8
    aggregate_density: float = 2700.0
    binder_density: float = 1030.0
    air_voids_percent: float = 4.0
    effective_aggregate_density: float | None = None
    where: str = "mix"

    def __post_init__(self):
        w = self.where
        for key in ("aggregate_density", "binder_density"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and v > 0.0 and math.isfinite(v)):
                raise ConfigError(f"{w}.{key}", v, "must be a positive density (kg/m³)")
        pb = self.binder_content_percent
        if not (isinstance(pb, (int, float)) and 0.0 <= pb < 100.0):
            raise ConfigError(f"{w}.binder_content_percent", pb, "must be ≥ 0 and < 100 (% by mass of the mix)")
        vv = self.air_voids_percent
        if not (isinstance(vv, (int, float)) and 0.0 <= vv < 100.0):
            raise ConfigError(f"{w}.air_voids_percent", vv, "must be ≥ 0 and < 100 (% of the volume); typical "
                              "dense mixes 3–6")
        if self.effective_aggregate_density is not None:
            gse = self.effective_aggregate_density
            if not (isinstance(gse, (int, float)) and math.isfinite(gse) and gse >= self.aggregate_density):
                raise ConfigError(f"{w}.effective_aggregate_density", gse, "must be at least aggregate_density "
                                  "(absorbed binder only raises it); nearest feasible: "
                                  f"{self.aggregate_density:g} kg/m³")
            pb_min = self.absorbed_binder_percent / (1.0 + self.absorbed_binder_percent / 100.0)
            if pb < pb_min:
                raise ConfigError(f"{w}.binder_content_percent", pb, "is less than the aggregate absorbs "
                                  f"({self.absorbed_binder_percent:.3g} % of the aggregate mass), leaving no "
                                  f"binder to fill the voids; nearest feasible: {pb_min:.3g}")

    @property
    def gsb(self) -> float:
        """Bulk specific gravity of the aggregate (-)."""
        return self.aggregate_density / WATER_DENSITY

    @property
    def gse(self) -> float:
        """Effective specific gravity of the aggregate (-)."""
        return (self.effective_aggregate_density or self.aggregate_density) / WATER_DENSITY

    @property
    def gb(self) -> float:
        """Specific gravity of the binder (-)."""
        return self.binder_density / WATER_DENSITY

    @property
    def absorbed_binder_percent(self) -> float:
        """Pba: binder absorbed into the aggregate, % by mass of the aggregate."""
        return 100.0 * self.gb * (self.gse - self.gsb) / (self.gsb * self.gse)

    @property
    def gmm(self) -> float:
        """Theoretical maximum specific gravity (-)."""
        return gmm(self.binder_content_percent, self.gse, self.gb)

    @property
    def gmb(self) -> float:
        """Bulk specific gravity at the target air voids (-)."""
        return gmb(self.gmm, self.air_voids_percent)

    @property
    def density(self) -> float:
        """Bulk density of the compacted mix (kg/m³)."""
        return self.gmb * WATER_DENSITY

    @property
    def vma_percent(self) -> float:
        """Voids in the mineral aggregate (% of the volume)."""
        return vma(self.gmb, self.binder_content_percent, self.gsb)

    @property
    def vfa_percent(self) -> float:
        """Voids filled with asphalt (% of VMA)."""
        return vfa(self.vma_percent, self.air_voids_percent)

    def volume_fractions(self, passing_at_cut: float, max_coarse_fraction: float | None = None) -> VolumeFractions:
        """The specimen's volume fractions for a cut size at which ``passing_at_cut`` % of the
        aggregate passes (``Gradation.passing_at(cut)``). With ``max_coarse_fraction`` (0–1,
        what the stones can pack) a coarse fraction above it is refused, naming the nearest
        feasible air voids."""
        if not (isinstance(passing_at_cut, (int, float)) and 0.0 <= passing_at_cut < 100.0):
            raise ConfigError("passing_at_cut", passing_at_cut, "must be ≥ 0 and < 100 (% of the aggregate "
                              "passing the cut size; at 100 no particles would be left)")
        pc = 1.0 - passing_at_cut / 100.0
        agg = 1.0 - self.vma_percent / 100.0
        coarse = agg * pc
        if max_coarse_fraction is not None and coarse > max_coarse_fraction:
            # coarse = Pc Gmm (1 − VV/100) Ps / (100 Gsb): the air voids that bring it down to the limit
            vv = 100.0 * (1.0 - max_coarse_fraction * 100.0 * self.gsb
                          / (pc * self.gmm * (100.0 - self.binder_content_percent)))
            raise ConfigError(f"{self.where}.air_voids_percent", self.air_voids_percent,
                              f"gives a coarse-particle volume fraction of {coarse:.4f}, above the "
                              f"{max_coarse_fraction:.4f} that the stones can pack; nearest feasible: "
                              f"{math.ceil(vv * 100.0) / 100.0:.2f}")
        vv = self.air_voids_percent / 100.0
        return VolumeFractions(agg, coarse, agg * (1.0 - pc), self.vma_percent / 100.0 - vv, 1.0 - coarse - vv, vv)

    def coarse_aggregate_mass(self, mould_volume: float, passing_at_cut: float) -> float:
        """Mass (kg) of the aggregate above the cut in a specimen of ``mould_volume`` m³ at
        the target air voids: coarse fraction × volume × aggregate density."""
        if not (isinstance(mould_volume, (int, float)) and mould_volume > 0.0 and math.isfinite(mould_volume)):
            raise ConfigError("mould", mould_volume, "the specimen's volume must be positive (m³)")
        return self.volume_fractions(passing_at_cut).coarse * mould_volume * self.aggregate_density

    def to_dict(self, passing_at_cut: float | None = None) -> dict:
        """Gmm, Gmb, VV, VMA, VFA (and, for a cut, the volume fractions): JSON ready."""
        d = {"gmm": self.gmm, "gmb": self.gmb, "density": self.density, "air_voids_percent": self.air_voids_percent,
             "vma_percent": self.vma_percent, "vfa_percent": self.vfa_percent}
        if passing_at_cut is not None:
            f = self.volume_fractions(passing_at_cut)
            d.update({f"{k}_volume_fraction": v for k, v in f._asdict().items()})
        return d


def specimen_volumetrics(coarse_volume: float, specimen_volume: float, mix: Mix, passing_at_cut: float) -> dict:
    """Volumetrics of a built specimen from its particles' exact solid volume.

    ``coarse_volume`` (m³): the particles' solid volume (above the cut); ``specimen_volume``
    (m³): the volume the specimen fills (mould section × compacted height); the mastic that
    goes with those particles holds the fine aggregate (the mass passing the cut in the same
    gradation) and the mix's binder. Then VV is what particles and mastic leave, and Gmb, VMA
    and VFA follow by the relations above. Returns coarse_volume_fraction and porosity (the
    DEM porosity of the particles alone, 1 − coarse), mastic_volume_fraction,
    air_voids_percent, gmb, vma_percent, vfa_percent. At the coarse fraction of
    ``mix.volume_fractions`` it gives back the mix's VV, VMA and VFA."""
    for key, v in (("coarse_volume", coarse_volume), ("specimen_volume", specimen_volume)):
        if not (isinstance(v, (int, float)) and v > 0.0 and math.isfinite(v)):
            raise ConfigError(key, v, "must be a positive volume (m³)")
    if not (isinstance(passing_at_cut, (int, float)) and 0.0 <= passing_at_cut < 100.0):
        raise ConfigError("passing_at_cut", passing_at_cut, "must be ≥ 0 and < 100 (%)")
    pc = 1.0 - passing_at_cut / 100.0
    aggregate_mass = coarse_volume * mix.aggregate_density / pc
    aggregate = aggregate_mass / mix.aggregate_density / specimen_volume
    mix_mass = aggregate_mass * 100.0 / (100.0 - mix.binder_content_percent)
    gmb_value = mix_mass / specimen_volume / WATER_DENSITY
    vv = air_voids(gmb_value, mix.gmm)
    vma_value = 100.0 * (1.0 - aggregate)
    coarse = coarse_volume / specimen_volume
    return {"coarse_volume_fraction": coarse, "porosity": 1.0 - coarse,
            "mastic_volume_fraction": 1.0 - coarse - vv / 100.0, "air_voids_percent": vv, "gmb": gmb_value,
            "vma_percent": vma_value, "vfa_percent": vfa(vma_value, vv)}


def mix_from_config(table: dict, where: str = "mix") -> tuple[Mix, dict]:
    """The ``[mix]`` table of a specimen config (``MIX_KEYS``) → (the Mix, the resolved table)."""
    cfg = validate_table(MIX_KEYS, table, where)
    return Mix(**cfg, where=where), cfg


MOULD_KEYS = {
    "shape": Key("str", "cylinder", "-", "cylinder (diameter, height) or prism (length, width, height)",
                 ("cylinder", "prism")),
    "diameter": Key("float", 0.100, "m", "cylinder diameter", min=0.0, min_open=True),
    "height": Key("float", 0.150, "m", "specimen height", min=0.0, min_open=True),
    "length": Key("float", None, "m", "prism length", min=0.0, min_open=True),
    "width": Key("float", None, "m", "prism width", min=0.0, min_open=True),
}


def mould_volume(table: dict, where: str = "mould") -> tuple[float, dict]:
    """The ``[mould]`` table (``MOULD_KEYS``) → (the specimen's volume in m³, the resolved
    table, with only the keys of its shape)."""
    cfg = validate_table(MOULD_KEYS, table, where)
    if cfg["shape"] == "cylinder":
        for k in ("length", "width"):
            if cfg[k] is not None:
                raise ConfigError(f"{where}.{k}", cfg[k], "is a prism key; a cylinder takes diameter and height")
        del cfg["length"], cfg["width"]
        return math.pi * 0.25 * cfg["diameter"] ** 2 * cfg["height"], cfg
    if "diameter" in table:
        raise ConfigError(f"{where}.diameter", table["diameter"], "is a cylinder key; a prism takes length, width "
                          "and height")
    for k in ("length", "width"):
        if cfg[k] is None:
            raise ConfigError(f"{where}.{k}", None, "a prism needs length, width and height (m)")
    del cfg["diameter"]
    return cfg["length"] * cfg["width"] * cfg["height"], cfg
