"""Figures of an `mcwave cost SCENE` file: the statistical error against core-seconds
(measured points and the fitted N^rate law for each quantity) and, for the wave equation,
each grid's estimate of c_R with the continuum value from Richardson's rule."""
import os

import h5py
import numpy as np

from . import pyplot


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
    plt = pyplot()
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


def figures(path):
    plt = pyplot()
    with h5py.File(path, "r") as f:
        fig, ax = plt.subplots(figsize=(7, 5))
        statistical(f, ax)
        made = [("statistical", fig, {})]
        if "discretisation" in f:
            made.append(("grid", grid(f), {}))
    return made
