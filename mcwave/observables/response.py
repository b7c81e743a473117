"""Averaged response to the point load, its peaks, and the renormalised ray speed c_R.

Also how well the mean is resolved: the spread of single responses (sqrt of the summed
per-site variances), its growth rate per layer (parametric growth under noise that is
redrawn in time, PHYSICS.md 5.3), and the signal-to-noise ratio of the mean,
||<G>|| / ||stderr||. Below SNR_BURIED the mean is buried in noise and says so."""
import numpy as np

from .. import peaks
from ..results import Quantity, Row, Section
from .base import Moments, Observable, jackknife_groups, key


SNR_BURIED = 3.0


def growth_rate(depths, spread):
    """Least-squares slope of log(spread^2) against layer: the variance growth rate."""
    n = np.asarray(depths, dtype=np.float64)
    ok = (n > 0) & np.isfinite(spread) & (spread > 0)
    if ok.sum() < 2:
        return np.nan
    return float(np.polyfit(n[ok], 2.0 * np.log(spread[ok]), 1)[0])


class Response(Observable):
    """<G(x, z)>: stress per site at the recorded depths per unit point load."""

    name = "response"
    channels = ("point",)

    @property
    def estimates(self):
        if self.model.has_rays:
            return ("G", "peak_right", "peak_left", "width_right", "width_left", "c_R")
        return ("G", "peak_centre", "width")

    def new_tally(self):
        return {key("G", di): Moments.empty(self.model.L) for di in range(len(self.depths))}

    def tally_bytes(self):
        return 16 * len(self.depths) * self.model.L

    def accumulate(self, tally, di, n, batch):
        field = batch.stress(n)[batch.channel("point")]
        tally[key("G", di)].add(field / self.scene.load.point)

    # ---- estimators on a merged tally
    def _profiles(self, tally):
        return np.stack([tally[key("G", di)].mean for di in range(len(self.depths))])

    def peak_windows(self, tally):
        """Per depth, the fit windows of the two peaks, found on this tally's mean (None
        for models without rays)."""
        if not self.model.has_rays:
            return None
        return [peaks.two_peak_windows(g, self.model.centre) for g in self._profiles(tally)]

    def peak_table(self, tally, windows=None):
        """Per depth: right and left peak positions and widths (physical units), fitted in
        `windows` (default: found on this tally); for models without rays, the centroid
        and width of the single peak."""
        m = self.model
        if m.has_rays and windows is None:
            windows = self.peak_windows(tally)
        out = []
        for di, g in enumerate(self._profiles(tally)):
            if m.has_rays:
                out.append(peaks.two_peaks(g, m.centre, windows[di]))
            else:
                out.append(peaks.central_peak(g, m.centre))
        return np.asarray(out) * m.dx

    def ray_speed(self, tally, windows=None):
        table = self.peak_table(tally, windows)
        z = np.asarray(self.depths, dtype=np.float64) * self.model.dz
        use = z > 0
        if not use.any():
            return np.nan
        return peaks.ray_speed(z[use], 0.5 * (table[use, 0] - table[use, 1]))

    def finalize(self, total, blocks):
        m = self.model
        n, mean, err = self.moments(total, "G")
        x = (np.arange(m.L) - m.centre) * m.dx
        z = np.asarray(self.depths, dtype=np.float64) * m.dz
        windows = self.peak_windows(total)         # fixed for every jackknife replicate
        table, table_err = jackknife_groups(blocks, lambda t: self.peak_table(t, windows))
        q = {
            "x": Quantity(x, "length (dx)", "horizontal position of each site"),
            "depth": Quantity(np.asarray(self.depths), "layers", "recorded depths (layer index n)"),
            "z": Quantity(z, "length (dz)", "recorded depths in physical units"),
            "G": Quantity(mean, "fraction of the point load per site",
                          "averaged response <G(x, z)> (rows: recorded depths)", err, n,
                          "standard error over realisations"),
        }
        spread = np.sqrt(np.nansum(err**2, axis=1) * n)
        with np.errstate(divide="ignore", invalid="ignore"):   # no noise: infinite SNR
            snr = np.sqrt((mean**2).sum(axis=1)) / np.sqrt(np.nansum(err**2, axis=1))
        rate = growth_rate(self.depths, spread)
        buried = bool(not snr[-1] >= SNR_BURIED)
        q["spread"] = Quantity(spread, "fraction of the point load", "rms size of single responses' "
                               "deviation from the mean, sqrt(sum_i var G_i), per depth")
        q["snr"] = Quantity(snr, "1", "signal to noise of the mean response, ||<G>|| / ||stderr||")
        q["variance_growth_rate"] = Quantity(np.array([rate]), "1/layer",
                                             "slope of log(spread^2) against depth (parametric growth)")
        rows = [Row(f"SNR of <G> n={self.depths[-1]}", snr[-1],
                    note="BURIED IN NOISE: the mean is not resolved" if buried else "")]
        if np.isfinite(rate) and rate > 1e-3:
            rows.append(Row("variance growth rate per layer", rate))
        if m.has_rays:
            q["peak_right"] = _col(table, table_err, 0, n, "position of the right peak")
            q["peak_left"] = _col(table, table_err, 1, n, "position of the left peak")
            q["width_right"] = _col(table, table_err, 2, n, "rms width of the right peak")
            q["width_left"] = _col(table, table_err, 3, n, "rms width of the left peak")
            c, c_err = jackknife_groups(blocks, lambda t: np.array([self.ray_speed(t, windows)]))
            q["c_R"] = Quantity(c, "dx per dz", "renormalised ray speed: slope of the half peak "
                                "separation against depth", c_err, n, "jackknife over blocks")
            q["c0"] = Quantity(np.array([m.c0]), "dx per dz", "bare ray speed of the model")
            rows.append(Row("c_R (ray speed)", c[0], c_err[0], m.c0,
                            "mean buried in noise" if buried else "reference: bare c0"))
            rows.append(Row(f"peak width at n={self.depths[-1]}", 0.5 * (table[-1, 2] + table[-1, 3]),
                            0.5 * np.hypot(table_err[-1, 2], table_err[-1, 3])))
        else:
            q["peak_centre"] = _col(table, table_err, 0, n, "centroid of the response")
            q["width"] = _col(table, table_err, 1, n, "rms width of the response")
            rows.append(Row(f"response width^2 at n={self.depths[-1]}", table[-1, 1] ** 2,
                            2 * table[-1, 1] * table_err[-1, 1]))
        attrs = {"channel": "point", "point_load": self.scene.load.point, "point_width": self.scene.load.point_width,
                 "mean_buried_in_noise": buried, "snr_buried_below": SNR_BURIED}
        return Section(self.name, q, attrs, rows)


def _col(table, err, j, n, description):
    return Quantity(table[:, j], "length (dx)", description + " at each recorded depth",
                    err[:, j], n, "jackknife over blocks")
