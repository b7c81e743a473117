"""Weight-weight correlation C(D) of the response to the zero-mean part of a random
overload, without gravity (docs/physics.md section 6.7; E11, E12).

Per realisation C(D) = (1/L) sum_i y_i y_{i+D} (periodic), computed by FFT along the site
axis of the whole batch at once: numpy's FFT transforms every column with the same
operations in the same order, so the numbers do not depend on the batch size (tested to the
bit in tests/test_ensemble.py), and the batched call is 2.5-3x faster than a loop. The dataset
holds the response to the zero-mean part of the overload (the mean load is not run
through the medium), which is what exposes the side peaks at D = +-2 c_R z."""
import math

import numpy as np

from .. import peaks
from ..errors import SceneError
from ..results import Quantity, Row
from .base import Moments, Observable, jackknife_groups, key


def circular_autocorrelation(y):
    """(1/L) sum_i y_i y_{i+D} for D = -L//2 .. L - L//2 - 1, for each column of y (L, B)."""
    L = y.shape[0]
    f = np.fft.rfft(y, axis=0)
    return np.fft.fftshift(np.fft.irfft(f.real**2 + f.imag**2, n=L, axis=0), axes=0) / L


class Correlation(Observable):
    name = "correlation"
    reads = ("fluct",)

    @classmethod
    def check(cls, scene):
        if scene.load.overload is None or not scene.load.overload.random:
            raise SceneError("observables.correlation: needs a random overload (set load.overload)")

    estimates = ("C", "central_height", "side_position", "side_height")
    tally_dims = {"C": ("D",)}

    def new_tally(self):
        return {key("C", di): Moments.empty(self.model.L) for di in range(len(self.depths))}

    def tally_bytes(self):
        return 16 * len(self.depths) * self.model.L

    def accumulate(self, tally, di, n, batch):
        y = batch.stress(n)[batch.channel("fluct")]
        tally[key("C", di)].add(circular_autocorrelation(y))

    def side_region(self, n):
        """Sites (offsets D > 0, in cells) searched for the side peak at depth n: beyond
        half the ray separation for models with rays, beyond 4 sqrt(n) otherwise."""
        m = self.model
        lo = m.c0_cells * n if m.has_rays else 4.0 * math.sqrt(max(n, 1))   # half the ray separation
        return int(math.ceil(max(lo, 2.0))), m.L - m.centre

    def side_peaks(self, tally):
        """Per depth: side-peak position D (physical) and height, central height C(0), the
        side peak fitted on this tally's mean (peaks.fit_peak, refitted per replicate)."""
        m = self.model
        out = []
        for di, n in enumerate(self.depths):
            C = tally[key("C", di)].mean
            lo, hi = self.side_region(n)
            pos, _ = peaks.fit_peak(C, m.centre + lo, m.centre + hi)
            height = float(np.interp(pos, np.arange(C.size), C)) if math.isfinite(pos) else math.nan
            out.append(((pos - m.centre) * m.dx, height, C[m.centre]))
        return np.array(out)

    def finalize(self, total, blocks):
        m = self.model
        n, mean, err = self.moments(total, "C")
        table, table_err = jackknife_groups(blocks, self.side_peaks)
        z = np.asarray(self.depths, dtype=np.float64) * m.dz
        side_z = []
        for di, d in enumerate(self.depths):
            lo, hi = self.side_region(d)
            sl = slice(m.centre + lo, m.centre + hi)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(err[di, sl] > 0, mean[di, sl] / err[di, sl], np.nan)
            side_z.append(ratio[np.isfinite(ratio)].max() if np.isfinite(ratio).any() else np.nan)
        o = self.scene.load.overload
        d, jk = ("depth",), "jackknife over groups"
        q = {
            "D": Quantity((np.arange(m.L) - m.centre) * m.dx, "1", "separation D", dims=("D",),
                          scene_units="length"),
            "depth": self.depth_quantity(),
            "C": Quantity(mean, "1", "C(D) of the response to the zero-mean part of the overload",
                          err, n, "standard error over realisations", ("depth", "D"), "stress^2"),
            "central_height": Quantity(table[:, 2], "1", "C(0)", table_err[:, 2], n, jk, d, "stress^2"),
            "side_position": Quantity(table[:, 0], "1", "position of the highest peak at D > 0 "
                                      "outside the central region", table_err[:, 0], n, jk, d, "length"),
            "side_height": Quantity(table[:, 1], "1", "C at the side-peak position",
                                    table_err[:, 1], n, jk, d, "stress^2"),
            "side_max_z": Quantity(np.array(side_z), "1", "largest C/stderr in the side region "
                                   "(a side peak stands out when this is large)", dims=d),
            "side_bare": Quantity(2 * m.c0 * z, "1", "2 c0 z: side-peak position without disorder", dims=d,
                                  scene_units="length"),
        }
        rows = [Row(f"C(0) n={self.depths[-1]}", table[-1, 2], table_err[-1, 2],
                    note=f"overload variance {o.variance:g}")]
        if m.has_rays:
            rows.append(Row(f"side peak D n={self.depths[-1]}", table[-1, 0], table_err[-1, 0],
                            2 * m.c0 * z[-1], "reference: 2 c0 z"))
        rows.append(Row(f"side region max C/stderr n={self.depths[-1]}", side_z[-1],
                        note="no side peak expected" if not m.has_rays else ""))
        attrs = {"channel": "fluct", "part": "zero-mean part of the overload (mean load not run)",
                 "overload_variance": o.variance}
        return self.section(q, attrs, rows)

    def headline(self, section):
        side = [("side_position", -1, math.nan)] if self.model.has_rays else []
        return side + [("central_height", -1, math.nan)]
