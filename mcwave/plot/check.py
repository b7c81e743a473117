"""Figures of an `mcwave check` file (measured against predicted) and of an `mcwave check
--coverage` file (quoted error bars against the scatter over seeds).

    cR_sweep       1 - c_R^2/c0^2 over vbar2 against eps, c_R from second moments: frozen
                   noise (homogenised and second order) and block noise (second order on the
                   grid, per tau, with the Si formula for comparison)
    broadening     w^2 - w0^2 of the ray peaks against depth, with the lattice Bourret
                   prediction and 2 Gamma n
    correlation    C(D) near the side peak with the predicted C and peak positions; the
                   q-model's C(D) against the exact one
    qmodel         P(v) at three depths with 4 v exp(-2v) and the Richardson extrapolation
                   (the bins the check tests, and those it leaves out); <v^2> against
                   depth, exact curve
    tails          three-leg beta against disorder, extrapolated in depth, per assumed
                   prefactor of the fit, and beta per depth at the fit's own prefactor
    negative       negative-force frequencies against disorder
    mean_field     the local tail exponent against v on the mean-field tree and the lattice at
                   the deepest depth, with the tree's deep limit law and E3; the fitted beta
                   against depth
    pile_point     the response to a point force at the apex of an OSL wedge on two grids, against
                   the closure's rays x = +-l+ z
    coverage       per estimate, the scatter over seeds over the mean quoted error, with the
                   range the coverage test accepts
"""
import h5py
import numpy as np

from . import pyplot


def _g(group, name, default=None):
    return group[name][()] if name in group else default


def plot_cR(g):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    if "cR_frozen" in g:
        f = g["cR_frozen"]
        eps = _g(f, "eps")
        vb = eps**2 / 3
        ax = axes[0]
        ax.errorbar(eps, _g(f, "shift") / vb, _g(f, "shift_se") / vb, fmt="o", color="k",
                    label="measured (second moments)")
        ce = _g(f, "curve_eps")[1:]
        ax.plot(ce, _g(f, "curve_hom")[1:] / (ce**2 / 3), "-", label="homogenised (exact, k->0)")
        ax.plot(ce, _g(f, "curve_second")[1:] / (ce**2 / 3), "--", label="second order: vbar2")
        ax.set_xlabel("noise amplitude eps")
        ax.set_ylabel("(1 - c_R^2/c0^2) / vbar2")
        ax.set_title("frozen noise, cells of 4 sites")
        ax.legend(fontsize=8)
    if "cR_block" in g:
        b = g["cR_block"]
        ax = axes[1]
        eps, tau = _g(b, "eps"), _g(b, "tau")
        ce = _g(b, "curve_eps")[1:]
        for k, t in enumerate(_g(b, "curve_tau")):
            sel = tau == t
            vb = eps[sel] ** 2 / 3
            line = ax.plot(ce, _g(b, "curve_second")[k][1:] / (ce**2 / 3), "-", label=f"grid second order, tau={t}")
            ax.plot(ce, _g(b, "curve_si")[k][1:] / (ce**2 / 3), ":", color=line[0].get_color(),
                    label=f"Si formula, tau={t}")
            if "curve_cells" in b:
                ax.plot(ce, _g(b, "curve_cells")[k][1:] / (ce**2 / 3), "--", color=line[0].get_color(),
                        label=f"continuum cells formula, tau={t}")
            ax.errorbar(eps[sel], _g(b, "shift")[sel] / vb, _g(b, "shift_se")[sel] / vb, fmt="o",
                        color=line[0].get_color())
        ax.set_xlabel("noise amplitude eps")
        ax.set_ylabel("(1 - c_R^2/c0^2) / vbar2")
        ax.set_yscale("log")
        ax.set_title("block noise, cells of 4 sites, redrawn every tau layers")
        ax.legend(fontsize=7)
    return fig


def plot_broadening(g):
    plt = pyplot()
    p = g["peaks"]
    names = [n for n in ("peaks", "broadening") if n in p]
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4.2), squeeze=False)
    for ax, n in zip(axes[0], names):
        d = p[n]
        depth = _g(d, "depth")
        ax.errorbar(depth, _g(d, "dw2"), _g(d, "dw2_se"), fmt="o", color="k", label="measured - same scheme, no noise")
        ax.plot(depth, _g(d, "dw2_bourret"), "-s", label="lattice Bourret (engine cells)")
        ax.plot(np.r_[0, depth], np.r_[0, _g(d, "dw2_formula")], "--", label=r"$2 \Gamma n$")
        ax.set_xlabel("depth n (layers)")
        ax.set_ylabel("w^2 - w0^2 (sites^2)")
        ax.set_title(d.attrs.get("title", n))
        ax.legend(fontsize=8)
    return fig


def plot_correlation(g):
    plt = pyplot()
    c = g["correlation"]
    names = [n for n in ("corr_wave", "corr_threeleg", "corr_qmodel") if n in c]
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 4.2), squeeze=False)
    for ax, n in zip(axes[0], names):
        d = c[n]
        D, C, Ce, P = _g(d, "D"), _g(d, "C")[-1], _g(d, "C_se")[-1], _g(d, "C_pred")[-1]
        depth = _g(d, "depth")[-1]
        if n == "corr_qmodel":
            # even separations only: odd ones join independent sublattices, C = 0 exactly
            sel = (D >= -3 * _g(d, "side_lo")) & (D <= 3 * _g(d, "side_lo")) & (D % 2 == 0)
            ax.errorbar(D[sel], C[sel], Ce[sel], fmt=".", color="k", label="measured (even D)")
            ax.plot(D[sel], P[sel], "-", label="exact two-point recursion")
            ax.axvspan(_g(d, "side_lo"), D[sel].max(), alpha=0.15, label="side region")
            ax.set_title(f"q-model, n={depth}: no side peak (E12)")
        else:
            side, pred = _g(d, "side")[-1], _g(d, "side_pred")[-1]
            sel = np.abs(D - pred) <= 40
            ax.errorbar(D[sel], C[sel], Ce[sel], fmt=".", color="k", label="measured")
            ax.plot(D[sel], P[sel], "-", label="s2 <G>*<G> (predicted)")
            ax.axvline(pred, ls="--", label=f"predicted peak {pred:.2f}")
            ax.axvline(side, ls=":", color="k", label=f"measured peak {side:.2f}")
            ax.axvline(_g(d, "side_bare")[-1], ls="-.", color="gray", label="2 c0 n")
            ax.set_title(f"{n[5:]}, n={depth}")
        ax.set_xlabel("separation D")
        ax.set_ylabel("C(D)")
        ax.legend(fontsize=7)
    return fig


def plot_qmodel(g):
    plt = pyplot()
    q = g["qmodel"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    if "qmodel_uniform" in q:
        d = q["qmodel_uniform"]
        e = _g(d, "edges")
        c = 0.5 * (e[1:] + e[:-1])
        for k, n in enumerate(_g(d, "depth")):
            axes[0].errorbar(c, _g(d, "P")[k], _g(d, "P_se")[k], fmt=".", ms=3, label=f"measured n={n}")
        if "P_richardson" in d:
            use = _g(d, "bins_used").astype(bool)
            R, Re = _g(d, "P_richardson"), _g(d, "P_richardson_se")
            axes[0].errorbar(c[use], R[use], Re[use], fmt="x", ms=3, color="C3",
                             label="Richardson 2 P(16j) - P(4j), bins the check tests")
            axes[0].plot(c[~use], R[~use], "x", ms=3, color="0.6", label="Richardson, bins left out (counts, residual)")
        axes[0].plot(c, _g(d, "P_limit"), "-k", label="E1: 4 v exp(-2v)")
        axes[0].set_yscale("log")
        axes[0].set_ylim(1e-6, 2)
        axes[0].set_xlabel("v = w/<w>")
        axes[0].set_ylabel("P(v)")
        axes[0].set_title("q-model, uniform q")
        axes[0].legend(fontsize=8)
        ax = axes[1]
        ax.plot(_g(d, "curve_depth"), _g(d, "curve_v2"), "-", label="exact recursion, uniform q")
        ax.errorbar(_g(d, "depth"), _g(d, "v2"), _g(d, "v2_se"), fmt="o", color="k", label="measured")
        ax.axhline(1.5, ls="--", color="gray", label="E1 limit 3/2")
    if "qmodel_bounded" in q:
        d = q["qmodel_bounded"]
        axes[1].errorbar(_g(d, "depth"), _g(d, "v2"), _g(d, "v2_se"), fmt="s", color="C3",
                         label="measured, q_M = 0.8")
        axes[1].plot(_g(d, "depth"), _g(d, "v2_exact"), "x", color="C3", ms=10, label="exact, q_M = 0.8")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("depth j")
    axes[1].set_ylabel("<v^2>")
    axes[1].legend(fontsize=8)
    return fig


def plot_negative(g):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    if "negative" in g:
        d = g["negative"]
        pM = _g(d, "p_M")
        for k, lab in (("point_legs", "tensile legs, point load (light cone)"),
                       ("body_legs", "tensile legs, gravity"), ("body_stress", "grains pulled up, gravity")):
            axes[0].errorbar(pM, _g(d, k), _g(d, k + "_se"), fmt="o-", label=lab)
        axes[0].set_xlabel("p_M (p ~ U[0, p_M])")
        axes[0].set_ylabel("fraction")
        axes[0].set_title("three-leg lattice (no theory)")
        axes[0].legend(fontsize=8)
    if "cR_frozen" in g:
        f = g["cR_frozen"]
        axes[1].errorbar(_g(f, "eps"), _g(f, "negative"), _g(f, "negative_se"), fmt="o-")
        axes[1].set_xlabel("noise amplitude eps (frozen, cells of 4)")
        axes[1].set_ylabel("fraction of negative stress in the light cone")
        axes[1].set_title("wave equation (no theory)")
    return fig


def plot_tails(g):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    d = g["tails"]
    pM, beta, se = _g(d, "p_M"), _g(d, "beta"), _g(d, "beta_se")
    for k, a in enumerate(_g(d, "prefactor")):
        axes[0].errorbar(pM, beta[:, k], se[:, k], fmt="o-", label=f"fit of P/v^{a:g}")
    axes[0].axhline(1.0, color="k", lw=0.6)
    axes[0].set_xlabel("p_M (p ~ U[0, p_M])")
    axes[0].set_ylabel("beta extrapolated to infinite depth")
    axes[0].set_title("three-leg lattice (the seed: beta ~ 1 at p_M = 1, > 1 below)", fontsize=9)
    axes[0].legend(fontsize=8)
    depth = _g(d, "depth")
    for i, p in enumerate(pM):
        axes[1].errorbar(depth, _g(d, "beta_depth")[i], _g(d, "beta_depth_se")[i], fmt="o-", label=f"p_M={p:g}")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("depth j")
    axes[1].set_ylabel("beta at depth j (the scene's prefactor)")
    axes[1].legend(fontsize=8)
    return fig


def _plain_ticks(ax):
    """Plain numbers on a log x axis that spans less than a decade (not 2 x 10^0)."""
    from matplotlib.ticker import ScalarFormatter

    for put in (ax.xaxis.set_major_formatter, ax.xaxis.set_minor_formatter):
        f = ScalarFormatter()
        f.set_scientific(False)
        put(f)


def plot_mean_field(g):
    plt = pyplot()
    d = g["mean_field"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    v, depth, e3 = _g(d, "v_local"), _g(d, "depth"), float(_g(d, "beta_e3", np.nan))
    for name, label, mark in (("tree", "mean-field tree", "o"), ("lattice", "lattice", "s")):
        left.errorbar(v, _g(d, f"local_{name}")[-1], _g(d, f"local_{name}_se")[-1], fmt=mark, ms=4,
                      label=f"{label}, n={depth[-1]}")
        right.errorbar(depth, _g(d, f"beta_{name}"), _g(d, f"beta_{name}_se"), fmt=mark + "-", ms=4, label=label)
    if np.isfinite(_g(d, "local_limit")).any():
        left.plot(v, _g(d, "local_limit"), "k-", lw=1, label="the tree's deep limit law")
    left.set_title("tail exponent of the weight distribution, lattice against its mean-field tree", fontsize=9)
    for ax, xlabel, ylabel in ((left, "v = w / <w>", "local exponent d log(-log S) / d log v"),
                               (right, "depth n", "beta fitted on the tail window")):
        if np.isfinite(e3):
            ax.axhline(e3, color="C3", ls="--", lw=0.8, label=f"E3: log 2 / log(2 q_M) = {e3:.3f}")
        ax.set_xscale("log")
        _plain_ticks(ax)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
    return fig


def plot_pile_point(g):
    plt = pyplot()
    d = g["pile_point"]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    x = _g(d, "x")
    ax.plot(x, _g(d, "G"), label="dx = 1")
    ax.plot(x, _g(d, "G_fine"), label="dx = 1/2 (interpolated)")
    for s in (-1.0, 1.0):
        ax.axvline(s, color="k", lw=0.6, ls="--")
    ax.set_xlabel("x / (l+ z) at the deepest depth")
    ax.set_ylabel("G = szz / F (1/length)")
    ax.set_title("point force at the apex of an OSL wedge: the rays x = +-l+ z (dashed)", fontsize=9)
    ax.legend(fontsize=8)
    return fig


def figures(path):
    """[(name, Figure, data)] of every check the file has data for."""
    todo = [("cR_sweep", plot_cR, ("cR_frozen", "cR_block")), ("broadening", plot_broadening, ("peaks",)),
            ("correlation", plot_correlation, ("correlation",)), ("qmodel", plot_qmodel, ("qmodel",)),
            ("tails", plot_tails, ("tails",)), ("mean_field", plot_mean_field, ("mean_field",)),
            ("negative", plot_negative, ("negative", "cR_frozen")), ("pile_point", plot_pile_point, ("pile_point",))]
    with h5py.File(path, "r") as f:
        g = f["checks"]
        return [(name, fn(g), {}) for name, fn, need in todo if any(n in g for n in need)]


def coverage_figures(path):
    """The coverage file: each estimate's scatter over seeds / mean quoted error (1 when the
    error bars are right), with its standard error and the accepted range."""
    from ..check.coverage import PASS, POOLED

    plt = pyplot()
    rows = {False: [], True: []}         # headline scalars; quantities pooled over their elements
    with h5py.File(path, "r") as f:
        lo, hi = (float(r) for r in f.attrs["ratio_range"])
        for scene, g in f.items():
            for q, d in g.items():
                if isinstance(d, h5py.Group):
                    rows[q.endswith(POOLED)].append((f"{scene}: {q}", float(d.attrs["ratio"]),
                                                     float(d.attrs["ratio_se"]), str(d.attrs["verdict"])))
    out = []
    for name, pooled, title in (("coverage", False, "coverage of the quoted error bars: headline estimates"),
                                ("coverage_pooled", True, "every other quoted error, rms ratio over its elements")):
        if not rows[pooled]:
            continue
        labels, ratio, err, verdict = zip(*rows[pooled])
        ratio, err, y = np.array(ratio), np.array(err), np.arange(len(labels))
        fig, ax = plt.subplots(figsize=(8, 0.2 * len(labels) + 1.5))
        ax.axvspan(lo, hi, color="C2", alpha=0.15, label=f"accepted: [{lo:g}, {hi:g}]")
        ax.axvline(1.0, color="k", lw=0.6)
        ok = np.array([v == PASS for v in verdict])
        bar = np.nan_to_num(err)      # no bar where none is claimed (pooled) or known (untested)
        ax.errorbar(ratio[ok], y[ok], xerr=bar[ok], fmt="o", ms=3, label="pass")
        if (~ok).any():
            ax.errorbar(ratio[~ok], y[~ok], xerr=bar[~ok], fmt="x", ms=5, color="C3", label="fail or untested")
        ax.set_yticks(y, labels, fontsize=6)
        ax.set_xlabel("scatter over seeds / mean quoted standard error")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
        out.append((name, fig, {"ratio": (ratio, y, err)}))
    return out
