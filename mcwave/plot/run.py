"""Figures of a run's result file, one per observable family it holds. Each function takes
the file's tree (mcwave.load) and returns (name, Figure, data) or None when the file lacks
what it draws; data maps a curve's label to the arrays drawn (x, y[, error])."""
import math

import numpy as np

from . import pyplot

BAND = 0.25       # opacity of the one-standard-error bands


def figures(path):
    from ..api import load

    tree = load(path)
    made = [f(tree) for f in (response, peaks, histogram, correlation, correlation_total, negative, profile)]
    return [m for m in made if m is not None]


def units(var, default=""):
    """The unit of a variable for an axis label: its scene unit (length, 1/length, ...) where
    it has one, else its UDUNITS string; '' for a pure number."""
    u = str(var.attrs.get("scene_units", var.attrs.get("units", default)))
    return "" if u in ("1", "") else u


def axis(name, var=None):
    """An axis label: the (mathtext) name, and [unit] where there is one."""
    u = units(var) if var is not None else ""
    return f"{name} [{u}]" if u else name


def _depth_label(node, di):
    z = node["z"].values[di] if "z" in node else None
    n = int(node["depth"].values[di])
    return f"$n = {n}$" + (f", $z = {z:.4g}$" if z is not None and not math.isclose(z, n) else "")


def _node(tree, name):
    try:
        return tree[name]
    except KeyError:
        return None


def _extent(x, ys, keep=1e-3):
    """The x range where some curve exceeds `keep` of the largest |y| (the signal), padded."""
    amp = np.nanmax(np.abs(ys), axis=0)
    big = np.flatnonzero(amp > keep * np.nanmax(amp)) if np.isfinite(amp).any() else []
    if len(big) == 0:
        return x[0], x[-1]
    lo, hi = x[big[0]], x[big[-1]]
    pad = 0.05 * (hi - lo) + (x[1] - x[0])
    return max(x[0], lo - pad), min(x[-1], hi + pad)


def _band(ax, x, y, e, label):
    """A curve with its one-standard-error band; returns the line."""
    line, = ax.plot(x, y, lw=1.1, label=label)
    ax.fill_between(x, y - e, y + e, color=line.get_color(), alpha=BAND, lw=0)
    return line


def response(tree):
    r = _node(tree, "response")
    if r is None or "G" not in r:
        return None
    plt = pyplot()
    x = r["x"].values
    G, err = r["G"].values, r["G_stderr"].values
    fig, ax = plt.subplots(figsize=(8, 4.5))
    data = {}
    for di in range(G.shape[0]):
        lab = _depth_label(r, di)
        line = _band(ax, x, G[di], err[di], lab)
        data[f"G {di}"] = (x, G[di], err[di])
        if "G_clean" in r:
            ax.plot(x, r["G_clean"].values[di], "--", lw=0.8, color=line.get_color())
            data[f"G_clean {di}"] = (x, r["G_clean"].values[di])
    ax.set_xlim(*_extent(x, G))
    ax.axhline(0.0, color="0.6", lw=0.5)
    ax.set_xlabel(axis("$x$", r["x"]))
    ax.set_ylabel(axis(r"$\langle G(x, z) \rangle$", r["G"]))
    base = " (dashed: without disorder)" if "G_clean" in r else ""
    ax.set_title(f"mean response to the point load, one-standard-error bands{base}", fontsize=9)
    ax.legend(fontsize=8)
    return "response", fig, data


def peaks(tree):
    r = _node(tree, "response")
    if r is None or "peak_right" not in r:
        return None
    plt = pyplot()
    z = r["z"].values
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2))
    data = {}
    for side, mark in (("right", "o"), ("left", "s")):
        y, e = r[f"peak_{side}"].values, r[f"peak_{side}_stderr"].values
        a.errorbar(z, y, e, fmt=mark, ms=4, label=f"{side} peak")
        data[f"peak_{side}"] = (z, y, e)
        w, we = r[f"width_{side}"].values, r[f"width_{side}_stderr"].values
        b.errorbar(z, w, we, fmt=mark, ms=4, label=f"{side} peak")
        data[f"width_{side}"] = (z, w, we)
    zz = np.linspace(0.0, float(np.nanmax(z)), 50)
    c_R, c0 = float(r["c_R"].values), float(r["c0"].values)
    if math.isfinite(c_R):
        e = float(r["c_R_stderr"].values)
        for s in (1, -1):
            a.plot(zz, s * c_R * zz, "-", color="k", lw=0.8, label=rf"$\pm c_R z$, $c_R = {c_R:.5g} \pm {e:.2g}$"
                   if s > 0 else None)
        data["c_R"] = (zz, c_R * zz)
    for s in (1, -1):
        a.plot(zz, s * c0 * zz, ":", color="0.5", lw=0.8, label=rf"$\pm c_0 z$, $c_0 = {c0:.5g}$" if s > 0 else None)
    if "width_clean" in r:
        b.plot(z, r["width_clean"].values, "--", color="0.4", lw=0.8, label="without disorder")
        data["width_clean"] = (z, r["width_clean"].values)
    a.set_xlabel(axis("$z$", r["z"]))
    a.set_ylabel(axis("peak position $x$", r["peak_right"]))
    a.set_title("ray peaks (mean response)", fontsize=9)
    b.set_xlabel(axis("$z$", r["z"]))
    b.set_ylabel(axis("peak width", r["width_right"]))
    b.set_title("rms widths of the peaks", fontsize=9)
    a.legend(fontsize=7)
    b.legend(fontsize=7)
    return "peaks", fig, data


def histogram(tree):
    h = _node(tree, "histogram")
    if h is None or "P" not in h:
        return None
    from ..tails import tail_fit

    plt = pyplot()
    edges = h["edges"].values
    v = 0.5 * (edges[1:] + edges[:-1])
    width = float(edges[1] - edges[0])
    P, err, counts = h["P"].values, h["P_stderr"].values, h["counts"].values
    lo, hi = (float(t) for t in h.attrs["tail_range"])
    prefactor = float(h.attrs.get("tail_prefactor", 0.0))
    fig, ax = plt.subplots(figsize=(8, 4.5))
    data = {}
    for di in range(P.shape[0]):
        ok = P[di] > 0
        line, = ax.plot(v[ok], P[di][ok], ".", ms=3, label=_depth_label(h, di))
        ax.fill_between(v[ok], np.maximum(P[di][ok] - err[di][ok], P[di][ok] * 1e-3), P[di][ok] + err[di][ok],
                        color=line.get_color(), alpha=BAND, lw=0)
        data[f"P {di}"] = (v[ok], P[di][ok], err[di][ok])
        fit = tail_fit(v, counts[di][1:-1], counts[di].sum(), width, lo, hi, prefactor)
        if fit is not None:
            c, a, beta = fit
            t = np.linspace(max(lo, 1e-9), hi, 100)
            b, be = float(h["beta"].values[di]), float(h["beta_stderr"].values[di])
            ax.plot(t, np.exp(c - a * t**beta) * t**prefactor, "-", color=line.get_color(), lw=1.0,
                    label=rf"fit: $\beta = {b:.3g} \pm {be:.2g}$")
            data[f"fit {di}"] = (t, np.exp(c - a * t**beta) * t**prefactor, beta)
    ax.set_yscale("log")
    ax.set_xlabel(r"$v = w / \langle w \rangle$")
    ax.set_ylabel(r"$P(v)$")
    pre = rf"$v^{{{prefactor:g}}}\,$" if prefactor else ""
    ax.set_title(rf"stress histogram under gravity; tail fitted as {pre}$e^{{c - a v^\beta}}$ on "
                 rf"$v \in [{lo:g}, {hi:g}]$", fontsize=9)
    ax.legend(fontsize=7)
    return "histogram", fig, data


def correlation(tree):
    return _correlation(tree, "C", "", "correlation", "$C(D)$", "weight-weight correlation of the overload's response")


def correlation_total(tree):
    return _correlation(tree, "C_total", "total_", "correlation_total", r"$C_\mathrm{total}(D)$",
                        "full correlation of the weights (gravity plus the whole overload), about the exact mean")


def _correlation(tree, name, prefix, figure, ylabel, title):
    """C(D) (or C_total) per depth with its band, and the side peak where it is resolved."""
    c = _node(tree, "correlation")
    if c is None or name not in c:
        return None
    plt = pyplot()
    D = c["D"].values
    C, err = c[name].values, c[name + "_stderr"].values
    fig, ax = plt.subplots(figsize=(8, 4.5))
    data = {}
    pos, height = prefix + "side_position", prefix + "side_height"
    for di in range(C.shape[0]):
        line = _band(ax, D, C[di], err[di], _depth_label(c, di))
        data[f"{name} {di}"] = (D, C[di], err[di])
        if pos in c and math.isfinite(float(c[pos].values[di])):
            p, pe = float(c[pos].values[di]), float(c[pos + "_stderr"].values[di])
            ax.axvspan(p - pe, p + pe, color=line.get_color(), alpha=0.3)
            ax.plot([p], [float(c[height].values[di])], "v", color=line.get_color(),
                    label=rf"side peak $D = {p:.5g} \pm {pe:.2g}$")
            data[f"side {di}"] = (np.array([p]), np.array([float(c[height].values[di])]), np.array([pe]))
    ax.axhline(0.0, color="0.6", lw=0.5)
    ax.set_xlim(0.0, D[-1])
    ax.set_xlabel(axis("$D$", c["D"]))
    ax.set_ylabel(axis(ylabel, c[name]))
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return figure, fig, data


def negative(tree):
    g = _node(tree, "negative")
    if g is None:
        return None
    names = [k for k in g.data_vars if not k.endswith(("_stderr", "_clean", "_excess")) and "pc" not in k
             and g[k].dims == ("depth",)]
    if not names:
        return None
    plt = pyplot()
    z = g["z"].values if "z" in g else g["depth"].values
    fig, ax = plt.subplots(figsize=(8, 4.5))
    data = {}
    for name in names:
        y, e = g[name].values, g[f"{name}_stderr"].values
        line = ax.errorbar(z, y, e, fmt="o-", ms=4, lw=0.8, label=name.replace("_", " "))
        data[name] = (z, y, e)
        if f"{name}_clean" in g:
            ax.plot(z, g[f"{name}_clean"].values, "--", lw=0.8, color=line[0].get_color())
            data[f"{name}_clean"] = (z, g[f"{name}_clean"].values)
    ax.set_xlabel(axis("$z$", g["z"]) if "z" in g else "layer $n$")
    ax.set_ylabel("fraction below zero")
    ax.set_title("negative (tensile) forces against depth; dashed: without disorder", fontsize=9)
    ax.legend(fontsize=7)
    return "negative", fig, data


def profile(tree):
    p = _node(tree, "profile")
    if p is None or "szz" not in p:
        return None
    plt = pyplot()
    x = p["x"].values
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    data = {}
    for ax, name, sym in zip(axes, ("szz", "sxz"), (r"\sigma_{zz}", r"\sigma_{xz}")):
        y, e = p[name].values, p[f"{name}_stderr"].values
        for di in range(y.shape[0]):
            _band(ax, x, y[di], e[di], _depth_label(p, di))
            data[f"{name} {di}"] = (x, y[di], e[di])
            if f"{name}_exact" in p:
                ax.plot(x, p[f"{name}_exact"].values[di], "--", color="k", lw=0.7,
                        label="closed form" if di == 0 else None)
                data[f"{name}_exact {di}"] = (x, p[f"{name}_exact"].values[di])
        ax.set_xlim(*_extent(x, y))
        ax.set_xlabel(axis("$x$", p["x"]))
        ax.set_ylabel(axis(rf"$\langle {sym} \rangle$", p[name]))
        ax.legend(fontsize=7)
    axes[0].set_title("mean vertical stress across the pile", fontsize=9)
    axes[1].set_title("mean shear stress across the pile", fontsize=9)
    return "profile", fig, data
