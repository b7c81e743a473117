"""`mcwave plot FILE... [-o DIR]`: figures of any file mcwave writes, as PNG.

A run file gives one figure per observable family it holds (plot/run.py): the mean response
at each recorded depth with its error band and the noiseless baseline, the peaks' positions
and widths against depth with the fitted c_R, P(v) on log axes with the fitted tail, C(D)
with the side peak marked, the negative fractions against depth, a pile's profiles against
the closed form. A sweep's index file gives each headline estimate against the swept
parameter with the theory mcwave compares it with (plot/sweep.py); check and cost files
their own figures (plot/check.py, plot/cost.py). Every figure function returns the arrays
it drew, so the tests compare them with the file. Needs matplotlib and xarray (the analysis
extra)."""
import os

from ..errors import RunError

ANALYSIS = "pip install 'mcwave[analysis]'"


def configure(p):
    p.add_argument("files", nargs="+", metavar="FILE.h5", help="result, sweep index, check or cost files")
    p.add_argument("-o", "--out", metavar="DIR",
                   help="directory for the PNG files (default: beside each file, <stem>_plots/)")


def pyplot():
    """matplotlib's pyplot on the Agg backend (files only, no display)."""
    try:
        import matplotlib
    except ImportError:
        raise RunError(f"mcwave plot needs matplotlib: {ANALYSIS}") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figures(path):
    """[(name, Figure, data)] for the file at `path`: data maps each drawn curve's name to
    its (x, y[, error]) arrays."""
    from ..store import file_format
    from . import check, cost, run, sweep

    fmt = str(file_format(path) or "")

    makers = {"mcwave-result": run.figures, "mcwave-sweep": sweep.figures, "mcwave-check": check.figures,
              "mcwave-coverage": check.coverage_figures, "mcwave-cost": cost.figures}
    if fmt not in makers:
        raise RunError(f"{path}: not a file mcwave plots (format {fmt!r})")
    return makers[fmt](path)


def save(path, out=None):
    """Draw every figure of the file at `path` into `out` (default <stem>_plots/ beside it);
    returns the PNG paths written."""
    plt = pyplot()
    stem = os.path.splitext(os.path.basename(path))[0]
    out = out or os.path.join(os.path.dirname(os.path.abspath(path)), f"{stem}_plots")
    made = figures(path)
    os.makedirs(out, exist_ok=True)
    written = []
    for name, fig, _ in made:
        target = os.path.join(out, f"{stem}-{name}.png")
        fig.tight_layout()
        fig.savefig(target, dpi=110)
        plt.close(fig)
        written.append(target)
    return written


def main(args, comm):
    if comm.Get_rank() != 0:
        return 0
    for path in args.files:
        if not os.path.isfile(path):
            raise RunError(f"{path}: no such file")
    for path in args.files:
        for target in save(path, args.out):
            print(target)
    return 0
