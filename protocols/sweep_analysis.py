"""What a sweep's results say: main effects, a two-factor interaction and a sensitivity
ranking of the factors, as PNG plots and a table (sensitivity.csv).

Sensitivity: standardised regression coefficients SRC_i = b_i s_i / s_y of the linear fit
of a response y on the factors (a categorical factor enters as one indicator per level but
the first; its SRC is the root sum of squares of theirs), with the fit's R² (SRC² sums to
about R² for independent factors: a small R² says the response is not linear in them).
A Saltelli design also gets Sobol's first-order and total indices S1, ST with their 95 %
confidence half-widths (SALib, Saltelli 2002 / Jansen 1999 estimators); replicate seeds are
averaged per design point first. Factors are ranked by |SRC| (by ST where there are Sobol
indices). Only complete runs enter; a response that no run gives is left out.
"""
from __future__ import annotations

import math
import os

import numpy as np

from .sweep import Sweep

__all__ = ["DEFAULT_RESPONSES", "responses", "src", "sobol", "sensitivity", "main_effects_figure",
           "interaction_figure", "sensitivity_figure", "analyse"]

#: the figures a study of each protocol analyses unless its config names others
DEFAULT_RESPONSES = {
    "triaxial": ["cohesion_MPa", "friction_angle_deg"],
    "penetration": ["penetration_strength", "peak_load"],
    "specimen": ["air_voids_percent", "dem_porosity"],
}


def responses(sweep: Sweep, table) -> list[str]:
    """The responses to analyse: the sweep's, the protocol's defaults, or else every
    headline figure that varies; only those some complete run gives."""
    done = table[table["status"] == "complete"]
    names = sweep.responses or DEFAULT_RESPONSES.get(sweep.protocol, [])
    if not names:
        fixed = {"run", "point", "seed", "wall_time", "status", "error", "run_dir", *(f.name for f in sweep.factors)}
        names = [c for c in table.columns if c not in fixed and table[c].dtype.kind == "f"
                 and done[c].nunique(dropna=True) > 1]
    return [r for r in names if r in done.columns and done[r].notna().any()]


def _columns(sweep: Sweep, done) -> tuple[np.ndarray, list[tuple[str, int]]]:
    """The design matrix of the complete runs (one column per numeric factor, one per level
    but the first of a categorical one) and, per column, its factor's name."""
    cols, owner = [], []
    for f in sweep.factors:
        x = done[f.name]
        if f.numeric:
            cols.append(x.to_numpy(float))
            owner.append(f.name)
        else:
            for level in list(dict.fromkeys(x))[1:]:
                cols.append((x == level).to_numpy(float))
                owner.append(f.name)
    return (np.column_stack(cols) if cols else np.zeros((len(done), 0))), owner


def src(sweep: Sweep, table, response: str) -> tuple[dict[str, float], float]:
    """Standardised regression coefficients of ``response`` on the factors (factor name →
    SRC, signed for a numeric factor, NaN for one that does not vary) and the fit's R²,
    over the complete runs that give the response."""
    done = table[(table["status"] == "complete") & table[response].notna()]
    X, owner = _columns(sweep, done)
    y = done[response].to_numpy(float)
    out = {f.name: math.nan for f in sweep.factors}
    sy = float(np.std(y))
    if len(y) < 2 or sy == 0.0:
        return out, math.nan
    sx = X.std(axis=0)
    live = sx > 0
    Z = (X[:, live] - X[:, live].mean(axis=0)) / sx[live]
    A = np.column_stack([np.ones(len(y)), Z])
    coef, *_ = np.linalg.lstsq(A, (y - y.mean()) / sy, rcond=None)
    fit = A @ coef
    r2 = 1.0 - float(np.sum(((y - y.mean()) / sy - fit) ** 2)) / len(y)
    names = [o for o, keep in zip(owner, live) if keep]
    for f in sweep.factors:
        b = [c for c, o in zip(coef[1:], names) if o == f.name]
        if b:
            out[f.name] = float(b[0]) if f.numeric else float(math.sqrt(sum(c * c for c in b)))
    return out, r2


def sobol(sweep: Sweep, table, response: str) -> dict[str, dict] | None:
    """Sobol indices (factor → S1, S1_conf, ST, ST_conf) of ``response`` for a Saltelli
    design, or None (another design, or a design point without a complete run)."""
    if sweep.design != "saltelli":
        return None
    done = table[(table["status"] == "complete") & table[response].notna()]
    means = done.groupby("point")[response].mean()
    if len(means) < len(sweep.points):
        return None
    from SALib.analyze import sobol as sa
    y = means.reindex(range(len(sweep.points))).to_numpy(float)
    if float(np.std(y)) == 0.0:
        return None
    res = sa.analyze(sweep.problem(), y, calc_second_order=False, seed=1)
    return {f.name: {"S1": float(res["S1"][i]), "S1_conf": float(res["S1_conf"][i]),
                     "ST": float(res["ST"][i]), "ST_conf": float(res["ST_conf"][i])}
            for i, f in enumerate(sweep.factors)}


def sensitivity(sweep: Sweep, table):
    """The sensitivity table (pandas): per response and factor its SRC, |SRC|, the fit's R²,
    Sobol's S1, ST (NaN unless a Saltelli design) and the factor's rank (1: most
    influential) within the response."""
    import pandas as pd
    rows = []
    for r in responses(sweep, table):
        s, r2 = src(sweep, table, r)
        sb = sobol(sweep, table, r) or {}
        block = []
        for f in sweep.factors:
            si = sb.get(f.name, {})
            block.append({"response": r, "factor": f.name, "src": s[f.name], "abs_src": abs(s[f.name]), "r2": r2,
                          "S1": si.get("S1", math.nan), "S1_conf": si.get("S1_conf", math.nan),
                          "ST": si.get("ST", math.nan), "ST_conf": si.get("ST_conf", math.nan)})
        key = "ST" if sb else "abs_src"
        order = sorted(block, key=lambda b: -b[key] if math.isfinite(b[key]) else math.inf)
        for rank, b in enumerate(order, 1):
            b["rank"] = rank
        rows += order
    return pd.DataFrame(rows, columns=["response", "factor", "rank", "src", "abs_src", "r2", "S1", "S1_conf",
                                       "ST", "ST_conf"])


def _levels(sweep: Sweep, f, x, bins: int = 5):
    """The groups a factor's effect averages over: its levels, or for a sampled range
    ``bins`` equal-count bins (each at its mean value)."""
    if f.levels is not None:
        order = [f.label(v) if not f.numeric else float(v) for v in f.levels]
        return x, list(dict.fromkeys(order))
    import pandas as pd
    bins = pd.qcut(x, q=min(bins, x.nunique()), duplicates="drop")
    centre = x.groupby(bins, observed=True).transform("mean")
    return centre, sorted(centre.unique())


def main_effects_figure(sweep: Sweep, table, response: str):
    """One panel per factor: the mean of ``response`` (± its standard error) at each level
    (each bin of a sampled range), over every other factor and seed; complete runs only."""
    from matplotlib.figure import Figure
    done = table[(table["status"] == "complete") & table[response].notna()]
    n = len(sweep.factors)
    fig = Figure(figsize=(3.2 * n + 0.6, 3.4))
    axes = fig.subplots(1, n, sharey=True, squeeze=False)[0]
    for ax, f in zip(axes, sweep.factors):
        group, order = _levels(sweep, f, done[f.name])
        g = done[response].groupby(group)
        mean, se = g.mean().reindex(order), (g.std(ddof=1) / np.sqrt(g.count())).reindex(order).fillna(0.0)
        xs = np.arange(len(order)) if not f.numeric else np.asarray(order, float)
        if f.levels is None:
            ax.plot(done[f.name], done[response], ".", color="0.7", ms=4)
        ax.errorbar(xs, mean.to_numpy(float), yerr=se.to_numpy(float), marker="o", capsize=3)
        if not f.numeric:
            ax.set_xticks(xs, [str(o) for o in order], rotation=20, fontsize="small")
        ax.set_xlabel(f.name)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(response)
    fig.suptitle(f"main effects on {response}", fontsize="medium")
    fig.tight_layout()
    return fig


def interaction_figure(sweep: Sweep, table, response: str):
    """The mean of ``response`` against the first factor of ``sweep.interaction``, one line
    per level (or bin) of the second: parallel lines mean no interaction. None with fewer
    than two factors."""
    if len(sweep.factors) < 2:
        return None
    from matplotlib.figure import Figure
    by = {f.name: f for f in sweep.factors}
    fa, fb = by[sweep.interaction[0]], by[sweep.interaction[1]]
    done = table[(table["status"] == "complete") & table[response].notna()]
    ga, oa = _levels(sweep, fa, done[fa.name])
    gb, ob = _levels(sweep, fb, done[fb.name], bins=3)      # a sampled range: low, middle, high third
    means = done[response].groupby([ga, gb]).mean()
    fig = Figure(figsize=(5.5, 4.0))
    ax = fig.add_subplot()
    xs = np.arange(len(oa)) if not fa.numeric else np.asarray(oa, float)
    for b in ob:
        ys = np.array([means.get((a, b), math.nan) for a in oa], float)
        seen = np.isfinite(ys)             # a sampled design leaves some cells empty
        ax.plot(xs[seen], ys[seen], marker="o", label=f"{fb.name} = {b:.3g}" if isinstance(b, float) else f"{fb.name} = {b}")
    if not fa.numeric:
        ax.set_xticks(xs, [str(o) for o in oa], rotation=20, fontsize="small")
    ax.set_xlabel(fa.name)
    ax.set_ylabel(response)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"interaction of {fa.name} and {fb.name}", fontsize="medium")
    fig.tight_layout()
    return fig


def sensitivity_figure(sens):
    """Bars of |SRC| (and ST of a Saltelli design) per factor, one panel per response."""
    from matplotlib.figure import Figure
    rs = list(dict.fromkeys(sens["response"]))
    fig = Figure(figsize=(4.2 * max(1, len(rs)), 3.4))
    axes = fig.subplots(1, max(1, len(rs)), squeeze=False)[0]
    for ax, r in zip(axes, rs):
        s = sens[sens["response"] == r]
        y = np.arange(len(s))
        ax.barh(y - 0.2, s["abs_src"].fillna(0.0), height=0.4, label="|SRC|")
        if s["ST"].notna().any():
            ax.barh(y + 0.2, s["ST"].fillna(0.0), height=0.4, xerr=s["ST_conf"].fillna(0.0), label="Sobol ST")
        ax.set_yticks(y, list(s["factor"]))
        ax.invert_yaxis()
        ax.set_title(f"{r} (R² = {s['r2'].iloc[0]:.2f})", fontsize="medium")
        ax.grid(True, axis="x", alpha=0.3)
        ax.legend(fontsize="small")
    fig.tight_layout()
    return fig


def _png(fig, path: str) -> str:
    import io
    from dem.atomic import write_bytes
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_bytes(path, buf.getvalue())
    return path


def analyse(sweep: Sweep, table, out: str, plots: bool = True) -> tuple[object, list[str]]:
    """Write sensitivity.csv and (with ``plots``) sensitivity.png and per response
    main_effects_<response>.png and interaction_<response>.png into ``out``; returns the
    sensitivity table and the files written."""
    from dem.atomic import write_text
    sens = sensitivity(sweep, table)
    files = [write_text(os.path.join(out, "sensitivity.csv"), sens.to_csv(index=False))]
    if sens.empty or not plots:
        return sens, files
    files.append(_png(sensitivity_figure(sens), os.path.join(out, "sensitivity.png")))
    for r in dict.fromkeys(sens["response"]):
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in r)
        files.append(_png(main_effects_figure(sweep, table, r), os.path.join(out, f"main_effects_{safe}.png")))
        fig = interaction_figure(sweep, table, r)
        if fig is not None:
            files.append(_png(fig, os.path.join(out, f"interaction_{safe}.png")))
    return sens, files
