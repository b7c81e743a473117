"""Figures of a sweep: each headline estimate of the points' summaries against the first
numeric swept parameter, one curve per value of the others, with the theory mcwave prints
beside it (its "... theory: ..." rows) and the baseline reference where the summary has one.

An estimate is a summary row with a standard error; rows are matched across points by their
label without its trailing parenthesis (the fit window of "c_R (second moments, layers
64-255)" may differ from point to point)."""
import itertools
import re

import numpy as np

from . import pyplot

TRAILING = re.compile(r"\s*\([^()]*\)\s*$")
MAX_PANELS = 12


def quantity(label):
    """A summary label without its trailing parenthesis: 'c_R (second moments, ...)' -> 'c_R'."""
    label = label.rstrip()
    while TRAILING.search(label):
        label = TRAILING.sub("", label)
    return label


def rows(path):
    """{(observable, quantity): (value, stderr, reference)} of a point file's summary."""
    import h5py

    out = {}
    with h5py.File(path, "r") as f:
        s = f["summary"]
        cols = {k: s[k][()] for k in ("observable", "label", "value", "stderr", "reference")}
    dec = lambda x: x.decode() if isinstance(x, bytes) else str(x)  # noqa: E731
    for o, lab, v, e, r in zip(*(cols[k] for k in ("observable", "label", "value", "stderr", "reference"))):
        out.setdefault((dec(o), quantity(dec(lab))), (float(v), float(e), float(r)))
    return out


def figures(path):
    from ..errors import RunError
    from ..sweep import point_files, variable

    attrs, points = point_files(path)
    dotted = {variable(str(k)): str(k) for k in attrs["keys"]}      # the scene's own key names
    done = [(i, vals, p) for i, vals, status, p in points if status not in ("pending", "unreadable")]
    if not done:
        raise RunError(f"{path}: no point of this sweep has a result file yet")
    names = list(done[0][1])
    numeric = [n for n in names if all(isinstance(v[n], (int, float)) and not isinstance(v[n], bool)
                                       for _, v, _ in done)]
    if not numeric:
        raise RunError(f"{path}: no swept parameter is a number; nothing to plot against")
    xname = numeric[0]
    others = [n for n in names if n != xname]
    table = {i: rows(p) for i, _, p in done}
    estimates = [k for k in table[done[0][0]] if np.isfinite(table[done[0][0]][k][1])
                 and not k[1].startswith(" ") and all(k in t for t in table.values())]
    estimates = [k for k in estimates if len({table[i][k][0] for i, _, _ in done}) > 1][:MAX_PANELS]
    if not estimates:
        raise RunError(f"{path}: the points have no estimate with an error bar that varies")
    plt = pyplot()
    ncol = min(3, len(estimates))
    nrow = -(-len(estimates) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow), squeeze=False)
    data = {}
    curves = sorted({tuple(v[n] for n in others) for _, v, _ in done}, key=str)
    for ax, (obs, q) in zip(axes.ravel(), estimates):
        for curve, style in zip(curves, itertools.cycle("osD^v<>")):
            sel = sorted((v[xname], i) for i, v, _ in done if tuple(v[n] for n in others) == curve)
            x = np.array([s[0] for s in sel], dtype=float)
            vals = np.array([table[i][(obs, q)] for _, i in sel])
            lab = ", ".join(f"{dotted[n]} = {c}" for n, c in zip(others, curve)) or "estimate"
            line = ax.errorbar(x, vals[:, 0], vals[:, 1], fmt=style, ms=4, lw=0.8, capsize=2, label=lab)
            data[f"{obs}/{q} [{lab}]"] = (x, vals[:, 0], vals[:, 1])
            theory = [k for k in table[sel[0][1]] if k[0] == obs and k[1].startswith(f"{q} theory")]
            for (t_obs, t_q), dash in zip(theory, ("-", "--", "-.", ":")):
                y = np.array([table[i][(t_obs, t_q)][0] for _, i in sel])
                if np.isfinite(y).any():
                    ax.plot(x, y, dash, lw=0.9, color=line[0].get_color(),
                            label=t_q.split("theory:", 1)[-1].strip() if curve == curves[0] else None)
                    data[f"{t_obs}/{t_q} [{lab}]"] = (x, y)
            ref = vals[:, 2]
            if np.isfinite(ref).any():
                ax.plot(x, ref, ":", lw=0.8, color="0.5", label="reference" if curve == curves[0] else None)
                data[f"{obs}/{q} reference [{lab}]"] = (x, ref)
        ax.set_xlabel(dotted[xname])
        ax.set_title(f"{obs}: {q}", fontsize=9)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(estimates):]:
        ax.set_visible(False)
    fig.suptitle(f"{attrs.get('title') or attrs['source']}: {len(done)} of {len(points)} points", fontsize=10)
    return [("sweep", fig, data)]
