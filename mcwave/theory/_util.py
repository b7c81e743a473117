"""Helpers shared by the theory modules."""
import numpy as np

_QUAD = dict(epsabs=1e-13, epsrel=1e-12, limit=400)


def _out(x):
    """A 0-d result as a Python float, anything else as an ndarray."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def _check_vbar2(vbar2):
    v = np.asarray(vbar2, dtype=float)
    if np.any(v < 0) or np.any(v > 1):
        raise ValueError(f"vbar2 must lie in [0, 1], got {vbar2!r}")
    return v
