"""Plot what accuracy costs, from a file written by `mcwave cost SCENE`.

    python analysis/plot_cost.py results/cost-NAME.h5 [--out DIR]

Writes DIR/cost-NAME-statistical.png (error against core-seconds, measured points and
the fitted N^rate law for each quantity) and, for the wave equation,
DIR/cost-NAME-grid.png (each grid's estimate of c_R with the continuum value from
Richardson's rule). Needs matplotlib (the `analysis` extra)."""
import argparse
import os

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def statistical(f, ax):
    g = f["statistical"]
    t = g["core_seconds"][()]
    names = list(g["quantity"].asstr()[()])
    values = g["value"][()]
    for i, name in enumerate(names):
        rel = g["stderr"][i] / abs(values[i]) if values[i] != 0 else g["stderr"][i]
        line, = ax.loglog(t, rel, "o", label=f"{name} (rate {g['rate'][i]:.2f})")
        ax.loglog(t, rel[-1] * (t / t[-1]) ** g["rate"][i], "-", color=line.get_color(), lw=0.8)
    ax.set_xlabel("core-seconds")
    ax.set_ylabel("relative statistical error")
    ax.set_title(f"{os.path.basename(f.attrs['scene_source'])}: error against cost")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)


def grid(f):
    """One panel per quantity: each grid's estimate against h, with the continuum value."""
    d = f["discretisation"]
    h = 1.0 / d["level"][()]
    names = [n for n, q in d.items() if isinstance(q, h5py.Group)]
    fig, axes = plt.subplots(1, len(names), figsize=(5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names):
        q = d[name]
        ax.errorbar(h, q["values"][()], yerr=q["stderr"][()], fmt="o", capsize=3, label="grid estimates")
        if "continuum" in q.attrs:
            p, c = q.attrs["order"], q.attrs["continuum"]
            hh = np.linspace(0, h.max(), 50)
            v1 = q["values"][()][0]
            ax.plot(hh, c + (v1 - c) * (hh / h[0]) ** p, "-", lw=0.8,
                    label=f"Richardson: order {p:.2f}" + ("" if q.attrs.get("order_measured") else " (assumed)"))
            ax.plot([0], [c], "s", label=f"continuum {c:.5g}")
        ax.set_xlabel("grid spacing h (scene's dx = 1)")
        ax.set_title(name, fontsize=9)
        ax.set_xlim(left=-0.05)
        ax.legend(fontsize=7)
    fig.suptitle("discretisation error: the same medium on every grid")
    return fig


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("file")
    p.add_argument("--out", default=None, help="directory for the PNGs (default: next to the file)")
    a = p.parse_args(argv)
    out = a.out or os.path.dirname(os.path.abspath(a.file))
    os.makedirs(out, exist_ok=True)
    stem = os.path.splitext(os.path.basename(a.file))[0]
    made = []
    with h5py.File(a.file, "r") as f:
        if f.attrs.get("format") != "mcwave-cost":
            raise SystemExit(f"{a.file}: not an mcwave cost file")
        fig, ax = plt.subplots(figsize=(7, 5))
        statistical(f, ax)
        made.append(os.path.join(out, f"{stem}-statistical.png"))
        fig.savefig(made[-1], dpi=120, bbox_inches="tight")
        plt.close(fig)
        if "discretisation" in f:
            fig = grid(f)
            made.append(os.path.join(out, f"{stem}-grid.png"))
            fig.savefig(made[-1], dpi=120, bbox_inches="tight")
            plt.close(fig)
    for m in made:
        print(m)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
