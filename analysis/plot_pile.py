"""Base profiles of sandpile result files over the closed forms, like the seed's figure "comp".

    python analysis/plot_pile.py results/pile_bcc.h5 results/pile_fpa.h5 [-o comp.png]
           [--depth N] [--ife] [--yield]
    python analysis/plot_pile.py --bounds [results/pile_bcc.h5] [--phi 30] [-o bounds.png]

Upper panel: the reduced normal stress szz/(rho z) at the base against x/(c z); lower panel:
the reduced shear sxz/(rho z). Each file is drawn as points (every few cells) with its
closed form (docs/physics.md section 7.4, for the scene's closure, c0^2 and mu) as a line of the
same colour. A file with disorder also shows the standard error of the mean (error bars),
the fluctuations (a band of +-1 standard deviation over realisations), the same scheme
without noise (dashed), and, in a third panel, the frequency of negative szz per cell.
`--depth N` picks the recorded depth (layers; default: the deepest); `--ife` adds the active
IFE (Mohr-Coulomb) hump for the first file's repose angle; `--yield` adds a panel of the
Mohr-Coulomb yield function Y of each file's mean stresses (points) and closed form (line), with
the plastic zone's edge (dotted), like the seed's inset. Wedges and cones (geometry = "cone",
the closed form then the self-similar solution of docs/physics.md section 7.7) can be drawn
together: the horizontal axis is x/(c z), the distance from the axis over the base's half-width.
`--bounds` draws the seed's figure "bounds" instead: BCC at the slip plane against the active and
passive IFE limit states (docs/physics.md section 7.9) at the repose angle `--phi` (degrees,
default 30, or the first file's), the band between the two shaded and the stretches where BCC
lies outside it marked; a BCC result file given with it adds its points.
Prints the path it wrote.
"""
import argparse
import math
import os
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from mcwave.theory.pile import osl_profile, slip_plane_c0sq  # noqa: E402
from mcwave.theory.pile_ife import ife_bounds, ife_passive_profile, ife_passive_similarity  # noqa: E402
from mcwave.theory.pile_numerics import cone_profile, ife_active_profile  # noqa: E402

MARKERS = "osD^v<>p"


def read_profile(path, depth=None):
    """The profile section of a result file at one recorded depth, as a dict."""
    with h5py.File(path, "r") as f:
        if "profile" not in f:
            raise SystemExit(f"{path}: no /profile section (not a pile result file)")
        g = f["profile"]
        depths = list(g["depth"][()])
        if depth is None:
            di = len(depths) - 1
        elif depth in depths:
            di = depths.index(depth)
        else:
            raise SystemExit(f"{path}: depth {depth} not recorded (have {depths})")
        out = {k: g[k][()][di] for k in ("xi", "szz", "sxz", "szz_std", "sxz_std", "szz_stderr",
                                          "sxz_stderr", "negative_frequency",
                                          "negative_frequency_stderr", "z", "depth")}
        for k in ("yield", "yield_exact", "plastic_edge", "plastic_edge_exact"):
            out[k] = g[k][()][di] if k in g else None
        for k in ("szz_clean", "sxz_clean"):
            out[k] = g[k][()][di] if k in g else None
        out["attrs"] = dict(g.attrs)
        out["title"] = str(f.attrs.get("title", ""))
        out["realisations"] = int(f["timing"].attrs.get("realisations", 0))
    return out


def label_of(p):
    a = p["attrs"]
    text = {"bcc": "BCC", "fpa": "FPA", "osl": f"OSL mu = {a['mu']:+.2g}"}[str(a["closure"])]
    text += f", c0^2 = {a['c0sq']:.3g}"
    if is_cone(p):
        text = f"cone, {text}, {a['hoop']} hoop"
    else:
        text = f"wedge, {text}"
    if a["noise_amplitude"] > 0:
        text += f", random c0^2 eps = {a['noise_amplitude']:g} ({p['realisations']} piles)"
    return text


def is_cone(p):
    return str(p["attrs"].get("geometry", "wedge")) == "cone"


def closed_form(p, xi):
    a = p["attrs"]
    z = float(p["z"])
    x = xi * a["c"] * z
    if is_cone(p):
        szz, sxz = cone_profile(x, z, a["c"], a["c0sq"], a["mu"], a["rho"], str(a["hoop"]))
    else:
        szz, sxz = osl_profile(x, z, a["c"], math.sqrt(a["c0sq"]), a["mu"], a["rho"])
    return szz / (a["rho"] * z), sxz / (a["rho"] * z)


def plot(profiles, out, ife=False, yield_map=False):
    noisy = any(p["attrs"]["noise_amplitude"] > 0 for p in profiles)
    rows = 2 + int(noisy) + int(yield_map)
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 3.3 * rows), sharex=True)
    ax_y = axes[2 + int(noisy)] if yield_map else None
    xi_line = np.linspace(-1.08, 1.08, 2161)
    for k, p in enumerate(profiles):
        a = p["attrs"]
        rz = a["rho"] * float(p["z"])
        inside = np.abs(p["xi"]) <= 1.08
        xi = p["xi"][inside]
        step = max(1, int(len(xi) / 60))
        pick = slice(step // 2, None, step)
        ezz, exz = closed_form(p, xi_line)
        colour = f"C{k}"
        marker = MARKERS[k % len(MARKERS)]
        axes[0].plot(xi_line, ezz, "-", color=colour, lw=1.3, label=f"{label_of(p)}: closed form")
        axes[1].plot(xi_line, exz, "-", color=colour, lw=1.3)
        for ax, name in ((axes[0], "szz"), (axes[1], "sxz")):
            v = p[name][inside] / rz
            err = p[name + "_stderr"][inside] / rz
            if a["noise_amplitude"] > 0:
                sd = p[name + "_std"][inside] / rz
                ax.fill_between(xi, v - sd, v + sd, color=colour, alpha=0.15, lw=0,
                                label="+-1 std over piles" if name == "szz" else None)
                clean = p[name + "_clean"][inside] / rz
                ax.plot(xi, clean, "--", color="k", lw=0.9, zorder=3,
                        label="same scheme, no noise" if name == "szz" else None)
                ax.errorbar(xi[pick], v[pick], err[pick], fmt=marker, ms=3.5, color=colour,
                            mfc="none", capsize=1.5, lw=0.8,
                            label="mean +- stderr" if name == "szz" else None)
            else:
                ax.plot(xi[pick], v[pick], marker, ms=3.5, color=colour, mfc="none",
                        label=f"mcwave, n = {int(p['depth'])} layers" if name == "szz" else None)
        if ax_y is not None and p["yield"] is not None:
            ax_y.plot(xi[pick], p["yield"][inside][pick], marker, ms=3.5, color=colour, mfc="none")
            ax_y.plot(xi, p["yield_exact"][inside], "-", color=colour, lw=1.1, label=label_of(p))
            for sgn in (-1, 1):
                ax_y.axvline(sgn * p["plastic_edge_exact"], color=colour, ls=":", lw=0.9)
        if noisy and a["noise_amplitude"] > 0:
            f = p["negative_frequency"][inside]
            fe = p["negative_frequency_stderr"][inside]
            axes[2].fill_between(xi, f - fe, f + fe, color=colour, alpha=0.3, lw=0)
            axes[2].plot(xi, f, "-", color=colour, lw=1.0, label=label_of(p))
    if ife:
        a = profiles[0]["attrs"]
        phi = math.radians(a["phi_deg"])
        xs = xi_line * a["c"]
        szz, sxz = ife_active_profile(xs, 1.0, phi, 1.0)
        axes[0].plot(xi_line, szz, ":", color="k", lw=1.3, label="IFE active (Mohr-Coulomb): hump")
        axes[1].plot(xi_line, sxz, ":", color="k", lw=1.3)
    axes[0].set_ylabel("szz / (rho z)")
    axes[1].set_ylabel("sxz / (rho z)")
    kinds = sorted({"cone" if is_cone(p) else "wedge" for p in profiles})
    axes[0].set_title(f"base stresses of a sandpile ({' and '.join(kinds)}) against x/(c z)")
    axes[0].legend(fontsize=7, loc="upper right" if noisy else "lower center")
    axes[0].set_ylim(bottom=min(0.0, axes[0].get_ylim()[0]))
    for ax in axes:
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.axvline(0.0, color="0.8", lw=0.5)
        ax.grid(alpha=0.25)
    if ax_y is not None:
        ax_y.axhline(1.0, color="k", lw=0.7)
        ax_y.set_ylabel("yield function Y")
        ax_y.set_ylim(0.0, 1.15)
        ax_y.legend(fontsize=7, loc="lower right")
        ax_y.set_title("Mohr-Coulomb Y (1: failure); dotted: plastic edge (Y >= 0.99 outward)", fontsize=8)
    if noisy:
        axes[2].set_ylabel("frequency of szz < 0")
        axes[2].set_ylim(bottom=0.0)
        axes[2].legend(fontsize=7)
    return finish(fig, axes, out, "x / (c z)   (free surfaces at +-1)", 1.08)


def finish(fig, axes, out, xlabel, xmax):
    """Label the shared x axis, save the figure to ``out`` and return the path."""
    axes[-1].set_xlabel(xlabel)
    axes[-1].set_xlim(-xmax, xmax)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def plot_bounds(out, phi_deg, profiles=()):
    """The seed's figure "bounds": szz and sxz of BCC (slip plane), active and passive IFE."""
    phi = math.radians(phi_deg)
    b = ife_bounds(phi)
    sim = ife_passive_similarity(phi)
    c = 1.0 / math.tan(phi)
    xi = np.linspace(-1.0, 1.0, 4001)
    x = xi * c
    act = ife_active_profile(x, 1.0, phi, 1.0)
    pas = ife_passive_profile(x, 1.0, phi, 1.0)
    c0 = math.sqrt(slip_plane_c0sq(phi))
    bcc = osl_profile(x, 1.0, c, c0, 0.0, 1.0)
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.6), sharex=True)
    for k, ax in enumerate(axes):
        ax.fill_between(xi, np.minimum(act[k], pas[k]), np.maximum(act[k], pas[k]), color="0.85", lw=0,
                        label="between the IFE limit states" if k == 0 else None)
        ax.plot(xi, bcc[k], "-", color="C0", lw=1.6, label=f"BCC, slip plane (c0^2 = {c0 * c0:.3g})")
        ax.plot(xi, act[k], "--", color="C3", lw=1.3, label="IFE active (hump)")
        ax.plot(xi, pas[k], "-.", color="C2", lw=1.3, label="IFE passive (dip, matching planes)")
        for sgn in (-1, 1):
            ax.axvline(sgn * sim["sigma_m"] / c, color="C2", ls=":", lw=0.9)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.25)
    for a0, a1 in b["outside"]:
        for sgn in (-1, 1):
            sel = (sgn * xi >= a0) & (sgn * xi <= a1)
            axes[0].plot(xi[sel], bcc[0][sel], "-", color="k", lw=3.2, alpha=0.6,
                         label="BCC outside the band" if (sgn, a0) == (1, b["outside"][0][0]) else None)
    for k, p in enumerate(profiles):
        rz = p["attrs"]["rho"] * float(p["z"])
        inside = np.abs(p["xi"]) <= 1.0
        pick = slice(None, None, max(1, int(np.count_nonzero(inside) / 60)))
        marker = MARKERS[k % len(MARKERS)]
        axes[0].plot(p["xi"][inside][pick], p["szz"][inside][pick] / rz, marker, ms=3.5, mfc="none",
                     color="C0", label=f"mcwave: {label_of(p)}")
        axes[1].plot(p["xi"][inside][pick], p["sxz"][inside][pick] / rz, marker, ms=3.5, mfc="none",
                     color="C0")
    axes[0].set_ylabel("szz / (rho z)")
    axes[1].set_ylabel("sxz / (rho z)")
    out_txt = ", ".join(f"{a0:.3f}-{a1:.3f}" for a0, a1 in b["outside"])
    axes[0].set_title(f"phi = {phi_deg:g} deg: BCC against the IFE limit states; BCC below both at "
                      f"|x|/(c z) = {out_txt}", fontsize=9)
    axes[1].legend(*axes[0].get_legend_handles_labels(), fontsize=7, loc="lower right")
    return finish(fig, axes, out, "x / (c z)   (free surfaces at +-1; dotted: the passive matching planes)", 1.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="pile result files (HDF5; optional with --bounds)")
    ap.add_argument("-o", "--out", help="output PNG (default: beside the first file, "
                    "<stem>_profile.png)")
    ap.add_argument("--depth", type=int, help="recorded depth in layers (default: the deepest)")
    ap.add_argument("--ife", action="store_true", help="add the active IFE hump")
    ap.add_argument("--yield", dest="yield_map", action="store_true",
                    help="add a panel of the yield function Y and the plastic edge")
    ap.add_argument("--bounds", action="store_true",
                    help="draw BCC against the active and passive IFE limit states (figure 'bounds')")
    ap.add_argument("--phi", type=float, help="repose angle in degrees for --bounds (default: the "
                    "first file's, else 30)")
    args = ap.parse_args(argv)
    if args.bounds:
        profiles = [read_profile(p, args.depth) for p in args.files]
        phi = args.phi if args.phi is not None else (float(profiles[0]["attrs"]["phi_deg"]) if profiles else 30.0)
        if not 0.0 < phi < 90.0:
            ap.error(f"--phi must be in (0, 90) degrees, got {phi!r}")
        for path, p in zip(args.files, profiles):      # the curves are BCC at the slip plane, on a wedge, at phi
            a = p["attrs"]
            if (str(a["closure"]) != "bcc" or is_cone(p) or abs(float(a["phi_deg"]) - phi) > 1e-9
                    or abs(float(a["c0sq"]) - slip_plane_c0sq(math.radians(phi))) > 1e-12):
                ap.error(f"{path}: --bounds draws BCC at the slip plane on a wedge at phi = {phi:g} degrees; "
                         f"this file is {label_of(p)} (phi = {float(a['phi_deg']):.6g}, "
                         f"{'cone' if is_cone(p) else 'wedge'})")
        out = args.out or (os.path.splitext(args.files[0])[0] + "_bounds.png" if args.files else "ife_bounds.png")
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        print(plot_bounds(out, phi, profiles))
        return 0
    if not args.files:
        ap.error("give at least one pile result file (or --bounds)")
    profiles = [read_profile(p, args.depth) for p in args.files]
    out = args.out or os.path.splitext(args.files[0])[0] + "_profile.png"
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    print(plot(profiles, out, ife=args.ife, yield_map=args.yield_map))
    return 0


if __name__ == "__main__":
    sys.exit(main())
