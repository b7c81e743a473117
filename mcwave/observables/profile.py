"""Base profiles of a sandpile: szz and sxz against x/(c z) at the recorded depths, with the
closed forms of docs/physics.md section 7.4 beside them (the seed's figure "comp").

Per realisation, at each recorded depth: the cell averages szz(x), sxz(x) (their mean,
standard error and spread over realisations), which cells carry negative szz (below
-1e-12 times the mean |szz| over the pile, the convention of models/base.py), the fraction of
the pile's cells that do, the centre value szz(0) (linear extrapolation to the axis from the
two cells on each side, exact on the linear pieces of the closed form), and the base load
sum_i szz_i dx. The dip depth 1 - szz(0)/max_x szz and the position of the maximum are
nonlinear in the mean profile: jackknife over groups. With noise, the section also holds the
same scheme without noise on the same grid (one realisation), the baseline of the mean.

A cone (docs/physics.md section 7.7) stores the same quantities: its cells hold |x|-weighted
averages, its closed form is the self-similar solution (theory.pile_numerics), its centre value
extrapolates with the weights 7/4, -3/4 and its load is pi sum_i |x_i| szz_i dx. Both geometries
store the yield map (section 7.8): Y of the mean stresses and of the closed form per cell, and
the plastic zone's edge.

`PileDiagnostics` replaces the strip models' conservation check: per realisation,
sum_i szz_i dx + surface_loss = rho c z^2 (the weight of the pile above depth z; a cone's
rho pi (c z)^2 z / 3) to round-off.
"""
import math

import numpy as np
from numba import njit

from ..errors import SceneError
from ..models.base import NEGATIVE_RTOL, negative_fraction
from ..results import Quantity, Row
from ..stats import Extreme
from ..theory.pile import hoop_stress, osl_cell_averages, osl_profile, osl_sxx, yield_function, yield_function_3d
from ..theory.pile_numerics import cone_cell_averages, cone_profile, cone_similarity
from .base import Moments, Observable, jackknife_groups, key
from .diagnostics import Diagnostics

YIELD_TOLERANCE = 1e-2      # a cell counts as plastic where Y >= 1 - YIELD_TOLERANCE
YIELD_OUTER = 0.9           # the plastic edge is read from the cells with x/(c z) <= YIELD_OUTER


@njit(cache=True)
def negative_cells(field, i0, i1):
    """1.0 where field[i, b] < -NEGATIVE_RTOL * mean_{i0 <= i < i1} |field[., b]|, for sites
    i0 <= i < i1 (0.0 elsewhere): shape (L, B)."""
    L, B = field.shape
    scale = np.zeros(B)
    for i in range(i0, i1):
        for b in range(B):
            scale[b] += abs(field[i, b])
    n = max(i1 - i0, 1)
    for b in range(B):
        scale[b] *= NEGATIVE_RTOL / n
    out = np.zeros((L, B))
    for i in range(i0, i1):
        for b in range(B):
            if field[i, b] < -scale[b]:
                out[i, b] = 1.0
    return out


def centre_value(szz, h, cone=False):
    """szz on the axis from cell averages (..., L): the mean of the linear extrapolations from
    the cells at +-dx/2 and +-3dx/2, exact for a profile linear on [0, 2 dx]. A cone's cells
    hold |x|-weighted averages, a + b <x^2>/<x>, at <x^2>/<x> = 2 dx/3 and 14 dx/9 for the
    two cells: the weights are then 7/4 and -3/4."""
    wa, wb = (1.75, -0.75) if cone else (1.5, -0.5)
    right = wa * szz[..., h] + wb * szz[..., h + 1]
    left = wa * szz[..., h - 1] + wb * szz[..., h - 2]
    return 0.5 * (right + left)


class Profile(Observable):
    """szz, sxz at the base against x/(c z); load, centre value, dip, negative stresses."""

    name = "profile"
    reads = ("body",)
    kinds = ("pile",)
    baseline = True
    estimates = ("szz", "sxz", "centre", "load", "dip", "peak_xi", "negative_fraction",
                 "negative_frequency")
    PER_SITE = ("szz", "sxz", "negative")

    @classmethod
    def check(cls, scene):
        if scene.load.gravity == 0.0:
            raise SceneError("observables.profile: needs the pile's weight (set load.gravity = rho > 0)")
    PER_REALISATION = ("negative_fraction", "centre", "load", "surface_loss")
    tally_dims = {**dict.fromkeys(PER_SITE, ("x",)), **dict.fromkeys(PER_REALISATION, ("scalar",))}

    def __init__(self, plan):
        super().__init__(plan)
        if self.depths[0] < 3:
            raise SceneError(f"observables.depths: a pile profile needs depths >= 3 layers (the "
                             f"centre value uses two cells each side), got {self.depths[0]}")
        m = self.model
        self.spec = m.spec
        self._check_cells()
        self.rho = self.scene.load.gravity
        self.z = np.asarray(self.depths, dtype=np.float64) * m.dz

    def _check_cells(self):
        """The centre value reads two cells each side of the axis, so at every recorded depth
        the pile must cover them: pile_cells gives ceil(h - 1/2) cells a side, h = c n dz / dx,
        so h > 3/2 at the shallowest depth. With dz = courant dx / max(l+, |l-|) that is
        n courant c / max(l+, |l-|) > 3/2; for fpa (l+ l- = -1, l+ = tan(pi/4 - phi/2))
        c / |l-| = (1 - sin phi) / sin phi, so phi < arcsin(1 / (1 + 3 / (2 courant n)))."""
        m, s, n = self.model, self.spec, self.depths[0]
        h = s.c * n * m.dz / m.dx
        i0, i1 = m.pile_cells(n)
        if i1 - i0 >= 4:
            return
        need = int(math.floor(1.5 * m.dx / (s.c * m.dz))) + 1
        hint = f"record depths >= {need}"
        if s.closure == "fpa":
            limit = math.degrees(math.asin(1.0 / (1.0 + 1.5 / (s.courant * n))))
            hint = f"use phi < {limit:.4g} degrees at this depth and courant, or " + hint
        raise SceneError(f"model.phi: at the shallowest recorded depth n = {n} the pile's half-base c z covers "
                         f"{h:.3g} cells (phi = {math.degrees(s.phi):.6g} degrees, c = {s.c:.4g}, dz = courant dx "
                         f"/ max(l+, |l-|) = {m.dz:.3g}), and the profile needs more than 1.5 (two cells each "
                         f"side of the axis); {hint}")

    def new_tally(self):
        t = {}
        for di in range(len(self.depths)):
            for name in self.PER_SITE:
                t[key(name, di)] = Moments.empty(self.model.L)
            for name in self.PER_REALISATION:
                t[key(name, di)] = Moments.empty(1)
        return t

    def tally_bytes(self):
        return 16 * len(self.depths) * (len(self.PER_SITE) * self.model.L + len(self.PER_REALISATION))

    def accumulate(self, tally, di, n, batch):
        m, k = self.model, batch.channel("body")
        P = batch.stress(n)[k]
        S = m.shear(batch.state)[k]
        i0, i1 = m.pile_cells(n)
        tally[key("szz", di)].add(P)
        tally[key("sxz", di)].add(S)
        tally[key("negative", di)].add(negative_cells(P, i0, i1))
        tally[key("negative_fraction", di)].add(negative_fraction(P, i0, i1)[None, :])
        tally[key("centre", di)].add(centre_value(P.T, m.centre, m.cone)[None, :])
        tally[key("load", di)].add(m.base_load(batch.state)[k][None, :])
        tally[key("surface_loss", di)].add(m.surface_loss(batch.state)[k][None, :])

    # ---- references and estimators
    def exact(self):
        """Closed-form cell averages (szz, sxz) of the bare closure at each depth, (nd, L); for a
        cone the self-similar solution averaged with the weight |x| (theory.pile_numerics)."""
        s, edges = self.spec, self.model.edges()
        if self.model.cone:
            zz, xz = zip(*(cone_cell_averages(edges, z, s.c, s.c0sq, s.mu, self.rho, s.hoop) for z in self.z))
        else:
            zz, xz = zip(*(osl_cell_averages(edges, z, s.c, math.sqrt(s.c0sq), s.mu, self.rho)
                           for z in self.z))
        return np.array(zz), np.array(xz)

    def exact_centre(self):
        s = self.spec
        if self.model.cone:
            return self.rho * self.z * cone_similarity(s.c, s.c0sq, s.mu, s.hoop)["p0"]
        return np.array([float(osl_profile(0.0, z, s.c, math.sqrt(s.c0sq), s.mu, self.rho)[0])
                         for z in self.z])

    def exact_point(self, x, z):
        """The closed form's (szz, sxz, sxx, s_hh) at points x, depth z (s_hh NaN for a wedge)."""
        s = self.spec
        if self.model.cone:
            szz, sxz = cone_profile(x, z, s.c, s.c0sq, s.mu, self.rho, s.hoop)
        else:
            szz, sxz = osl_profile(x, z, s.c, math.sqrt(s.c0sq), s.mu, self.rho)
        sxx = osl_sxx(x, szz, sxz, math.sqrt(s.c0sq), s.mu)
        shh = hoop_stress(szz, sxz, sxx, s.hoop) if self.model.cone else np.full_like(szz, np.nan)
        return szz, sxz, sxx, shh

    def yield_map(self, x, szz, sxz):
        """Mohr-Coulomb Y per cell from (szz, sxz) with the bare closure's sxx (and, for a
        cone, its hoop stress); NaN outside the pile's cells and where szz + sxx <= 0."""
        s = self.spec
        sxx = osl_sxx(x, szz, sxz, math.sqrt(s.c0sq), s.mu)
        if self.model.cone:
            Y = yield_function_3d(szz, sxz, sxx, hoop_stress(szz, sxz, sxx, s.hoop), s.phi)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                Y = yield_function(szz, sxz, sxx, s.phi)
        inside = np.abs(x)[None, :] < s.c * self.z[:, None]
        return np.where(inside & (szz + sxx > 0), Y, np.nan)

    def plastic_edge(self, Y, x):
        """Per depth, x/(c z) of the plastic zone's inner edge on x > 0: the smallest cell
        centre from which every cell out to x/(c z) = YIELD_OUTER has Y >= 1 - YIELD_TOLERANCE
        (1: none). The cells nearer the surface are left out: Y is a ratio of stresses that
        vanish there, and carries the scheme's largest relative errors."""
        h = self.model.centre
        out = []
        for di, z in enumerate(self.z):
            xr, yr = x[h:], Y[di, h:]
            keep = xr <= YIELD_OUTER * self.spec.c * z
            xr, yr = xr[keep], yr[keep]
            ok = yr >= 1.0 - YIELD_TOLERANCE
            edge = 1.0
            for j in range(len(xr) - 1, -1, -1):
                if not ok[j]:
                    break
                edge = xr[j] / (self.spec.c * z)
            out.append(edge)
        return np.array(out)

    def exact_dip(self):
        """1 - szz(0)/max szz of the closed form (the maximum is on the apex ray x = l+ z
        when mu < 0, on the axis otherwise), and the position of the maximum in x/(c z)
        (NaN for the flat top of bcc)."""
        s, m = self.spec, self.model
        if m.cone:
            sim = cone_similarity(s.c, s.c0sq, s.mu, s.hoop)
            sg = np.linspace(0.0, s.c, 20001)
            p = sim["pq"](sg)[0]
            j = int(np.argmax(p))
            if p[j] <= sim["p0"] * (1.0 + 1e-12):
                return 0.0, (0.0 if s.mu > 0 else math.nan)
            return 1.0 - sim["p0"] / p[j], sg[j] / s.c
        if s.mu < 0:
            c0 = math.sqrt(s.c0sq)
            top = float(osl_profile(m.lp, 1.0, s.c, c0, s.mu, 1.0)[0])
            centre = float(osl_profile(0.0, 1.0, s.c, c0, s.mu, 1.0)[0])
            return 1.0 - centre / top, m.lp / s.c
        return 0.0, (0.0 if s.mu > 0 else math.nan)

    def clean(self):
        """The scheme without noise on the same grid (the plan's baseline): (szz, sxz) per depth."""
        base = self.plan.baseline()["profile"]
        return self.moments(base, "szz")[1], self.moments(base, "sxz")[1]

    def dip_table(self, tally):
        """Per depth: dip 1 - szz(0)/max szz and position x/(c z) of the maximum of <szz>."""
        m = self.model
        x = m.x()
        out = []
        for di, z in enumerate(self.z):
            szz = tally[key("szz", di)].mean
            centre = centre_value(szz, m.centre, m.cone)
            j = m.centre + int(np.argmax(szz[m.centre:]))
            top = max(szz[j], centre)
            dip = 1.0 - centre / top if top > 0 else math.nan
            xi = 0.0 if centre >= szz[j] else x[j] / (self.spec.c * z)
            out.append((dip, xi))
        return np.array(out)

    def finalize(self, total, blocks):
        m, s = self.model, self.spec
        nd = len(self.depths)
        # the words of the two geometries: the weight, the base sum, the load's units
        wt, wsum, lu = (("rho pi (c z)^2 z / 3", "pi sum_i |x_i| ", "force") if m.cone
                        else ("rho c z^2", "sum_i ", "force/length"))
        n, szz, szz_err = self.moments(total, "szz")
        _, sxz, sxz_err = self.moments(total, "sxz")
        _, neg, neg_err = self.moments(total, "negative")
        szz_std = np.stack([np.sqrt(total[key("szz", di)].variance) for di in range(nd)])
        sxz_std = np.stack([np.sqrt(total[key("sxz", di)].variance) for di in range(nd)])
        per = {name: self.moments(total, name) for name in self.PER_REALISATION}
        x = m.x()
        xi = x[None, :] / (s.c * self.z[:, None])
        ezz, exz = self.exact()
        if m.cone:
            weight = m.weight(self.z)           # rho pi (c z)^2 z / 3
            # the L1 norm of a cone weighs each cell by its share of the base, pi |x| dx
            wl1 = m.radius * math.pi * m.dx
            l1 = lambda d: (np.abs(d) * wl1).sum(axis=1) / weight  # noqa: E731
        else:
            weight = self.rho * s.c * self.z ** 2               # rho c z^2, the pile's weight
            l1 = lambda d: np.abs(d).sum(axis=1) * m.dx / weight  # noqa: E731
        l1_zz, l1_xz = l1(szz - ezz), l1(sxz - exz)
        Y = self.yield_map(x, szz, sxz)
        pts = [self.exact_point(x, z) for z in self.z]
        Y_exact = self.yield_map(x, np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
        edge, edge_exact = self.plastic_edge(Y, x), self.plastic_edge(Y_exact, x)
        table, table_err = jackknife_groups(blocks, self.dip_table)
        dip_ref, peak_ref = self.exact_dip()
        centre_ref = self.exact_centre()
        d, dx, se, jk = ("depth",), ("depth", "x"), "standard error over realisations", "jackknife over groups"
        q = {
            "depth": self.depth_quantity(),
            "z": Quantity(self.z, "1", "recorded depths below the apex, z = n dz", dims=d, scene_units="length"),
            "x": Quantity(x, "1", "cell centres", dims=("x",), scene_units="length"),
            "xi": Quantity(xi, "1", "x/(c z) of each cell at each depth (the free surfaces are "
                           "at +-1)", dims=dx),
            "szz": Quantity(szz, "1", "mean vertical normal stress szz per cell (rows: "
                            "depths)", szz_err, n, se, dx, "stress"),
            "sxz": Quantity(sxz, "1", "mean shear stress sxz per cell", sxz_err, n, se, dx, "stress"),
            "szz_std": Quantity(szz_std, "1", "fluctuations: standard deviation of szz "
                                "over realisations", dims=dx, scene_units="stress"),
            "sxz_std": Quantity(sxz_std, "1", "fluctuations: standard deviation of sxz "
                                "over realisations", dims=dx, scene_units="stress"),
            "szz_exact": Quantity(ezz, "1", f"closed form ({s.closure}, bare c0^2, mu) "
                                  f"averaged over each cell", dims=dx, scene_units="stress"),
            "sxz_exact": Quantity(exz, "1", "closed-form sxz averaged over each cell", dims=dx, scene_units="stress"),
            "l1_szz": Quantity(l1_zz, "1", f"{wsum}|<szz> - closed form| dx / ({wt})", dims=d),
            "l1_sxz": Quantity(l1_xz, "1", f"{wsum}|<sxz> - closed form| dx / ({wt})", dims=d),
            "centre": Quantity(per["centre"][1][:, 0], "1", "szz(0, z): extrapolated to "
                               "the axis from two cells each side", per["centre"][2][:, 0], n, se, d, "stress"),
            "centre_exact": Quantity(centre_ref, "1", "closed-form szz(0, z)", dims=d, scene_units="stress"),
            "load": Quantity(per["load"][1][:, 0], "1", f"base load {wsum}szz_i dx",
                             per["load"][2][:, 0], n, se, d, lu),
            "load_exact": Quantity(weight, "1", f"{wt}, the weight of the "
                                   "pile above depth z", dims=d, scene_units=lu),
            "surface_loss": Quantity(per["surface_loss"][1][:, 0], "1",
                                     "weight removed at the free surfaces by the scheme (load + "
                                     f"surface_loss = {wt})", per["surface_loss"][2][:, 0],
                                     n, se, d, lu),
            "dip": Quantity(table[:, 0], "1", "dip depth 1 - szz(0)/max_x <szz> (0: the "
                            "maximum is on the axis)", table_err[:, 0], n, jk, d),
            "dip_exact": Quantity(np.full(nd, dip_ref), "1", "closed-form dip depth", dims=d),
            "peak_xi": Quantity(table[:, 1], "1", "x/(c z) of the maximum of <szz> on x > 0 "
                                "(a cell centre: the jackknife error is 0 when every "
                                "leave-one-out mean peaks in the same cell)",
                                table_err[:, 1], n, jk, d),
            "peak_xi_exact": Quantity(np.full(nd, peak_ref), "1", "closed form: l+/c for mu < 0, "
                                      "0 for mu > 0, NaN for the flat top (mu = 0)", dims=d),
            "yield": Quantity(Y, "1", "Mohr-Coulomb yield function Y of the mean stresses per cell "
                              "(bare closure; Y = 1 at failure; NaN outside the pile)", dims=dx),
            "yield_exact": Quantity(Y_exact, "1", "Y of the closed form at the cell centres", dims=dx),
            "plastic_edge": Quantity(edge, "1", f"x/(c z) of the plastic zone's inner edge on x > 0: "
                                     f"Y >= 1 - {YIELD_TOLERANCE:g} from there to x/(c z) = "
                                     f"{YIELD_OUTER:g} (1: none)", dims=d),
            "plastic_edge_exact": Quantity(edge_exact, "1", "the same edge of the closed form's Y (whose "
                                           "Y >= 1 set is the wings |x| > l+ z of a wedge at or beyond "
                                           "failure, the surface alone of a cone)", dims=d),
            "negative_frequency": Quantity(neg, "1", "frequency of negative szz in each "
                                           "cell over realisations", neg_err, n, se, dx),
            "negative_fraction": Quantity(per["negative_fraction"][1][:, 0], "1",
                                          "fraction of the pile's base cells (|x| < c z) with "
                                          "negative szz", per["negative_fraction"][2][:, 0], n, se, d),
        }
        rows = []
        H = self.depths[-1]
        rz = self.rho * self.z[-1]
        rows.append(Row(f"szz(0)/(rho z) n={H}", q["centre"].data[-1] / rz,
                        q["centre"].stderr[-1] / rz, centre_ref[-1] / rz,
                        f"{s.closure}: closed form szz(0)"))
        rows.append(Row(f"base load/({wt}) n={H}", q["load"].data[-1] / weight[-1],
                        q["load"].stderr[-1] / weight[-1], 1.0,
                        f"surface loss {q['surface_loss'].data[-1] / weight[-1]:.1e}"))
        rows.append(Row(f"dip 1 - szz(0)/max szz n={H}", table[-1, 0], table_err[-1, 0], dip_ref,
                        "closed form"))
        if s.mu < 0:
            rows.append(Row(f"maximum at x/(c z) n={H}", table[-1, 1], table_err[-1, 1], peak_ref,
                            "closed form" if m.cone else "closed form: apex ray l+/c"))
        rows.append(Row(f"plastic edge x/(c z) n={H}", edge[-1], reference=edge_exact[-1],
                        note=f"Y >= 1 - {YIELD_TOLERANCE:g} outward, against the closed form's Y"))
        rows.append(Row(f"L1 |<szz> - closed form|/({wt}) n={H}", l1_zz[-1],
                        note="discretisation (and disorder) error"))
        attrs = {"channel": "body", "closure": s.closure, "phi_deg": math.degrees(s.phi),
                 "c": s.c, "c0sq": s.c0sq, "mu": s.mu, "slip_plane": s.slip_plane,
                 "rho": self.rho, "l_plus": m.lp, "l_minus": m.lm, "dx": m.dx, "dz": m.dz,
                 "courant": s.courant, "limiter": s.limiter, "noise_amplitude": s.noise,
                 "noise_ell": s.ell, "noise_tau": s.tau, "height": m.height,
                 "negative_rtol": NEGATIVE_RTOL, "yield_tolerance": YIELD_TOLERANCE,
                 "yield_outer": YIELD_OUTER}
        if m.cone:
            attrs.update({"geometry": s.geometry, "hoop": s.hoop})
        if s.noise > 0:
            czz, cxz = self.clean()
            q["szz_clean"] = Quantity(czz, "1", "the same scheme and grid without noise", dims=dx,
                                      scene_units="stress")
            q["sxz_clean"] = Quantity(cxz, "1", "sxz of the same scheme without noise", dims=dx,
                                      scene_units="stress")
            diff = l1(szz - czz)
            with np.errstate(divide="ignore", invalid="ignore"):
                zscore = np.where(szz_err > 0, np.abs(szz - czz) / szz_err, np.nan)
            zmax = np.array([np.nanmax(r) if np.isfinite(r).any() else np.nan for r in zscore])
            q["l1_szz_clean"] = Quantity(diff, "1", f"{wsum}|<szz> - szz_clean| dx / ({wt})", dims=d)
            q["clean_max_z"] = Quantity(zmax, "1", "largest |<szz> - szz_clean| / stderr over "
                                        "the cells", dims=d)
            centre_clean = centre_value(czz, m.centre, m.cone)
            q["centre_clean"] = Quantity(centre_clean, "1", "szz(0) without noise", dims=d, scene_units="stress")
            rows.append(Row(f"szz(0)/(rho z) without noise n={H}", centre_clean[-1] / rz,
                            note="same scheme and grid, noise off"))
            rows.append(Row(f"L1 |<szz> - no-noise|/({wt}) n={H}", diff[-1],
                            note=f"largest |difference|/stderr {zmax[-1]:.3g}"))
            mid = slice(m.centre - 2, m.centre + 2)
            rows.append(Row(f"szz fluctuation std/mean near the axis n={H}",
                            float(np.mean(szz_std[-1, mid]) / np.mean(szz[-1, mid]))))
            rows.append(Row(f"negative szz fraction in the pile n={H}", q["negative_fraction"].data[-1],
                            q["negative_fraction"].stderr[-1]))
            axis = slice(m.centre - 1, m.centre + 1)
            rows.append(Row(f"negative szz frequency on the axis n={H}", float(neg[-1, axis].mean()),
                            float(np.sqrt((neg_err[-1, axis] ** 2).mean())),
                            note="the two cells at x = +-dx/2"))
        return self.section(q, attrs, rows, coords=("z", "xi"))


    def headline(self, section):
        # the closed forms are the continuum's, not the scheme's: no exact expectation here
        return [("centre", -1, math.nan), ("dip", -1, math.nan), ("negative_fraction", -1, math.nan)]


class PileDiagnostics(Diagnostics):
    """E7 for a pile: sum_i szz_i dx + surface_loss = rho c z^2 (+ F, a point force) per
    realisation, to round-off."""

    tally_dims = {"conservation": ("channel",), "surface_loss": ("channel",)}

    def new_tally(self):
        t = {}
        for di in range(len(self.depths)):
            t[key("conservation", di)] = Extreme.empty(len(self.channels))
            t[key("surface_loss", di)] = Extreme.empty(len(self.channels))
        return t

    def tally_bytes(self):
        return 16 * len(self.depths) * len(self.channels)

    def accumulate(self, tally, di, n, batch):
        m = self.model
        # the weight above z, plus what the channel's load row carries (a point force: Plan.top_row)
        weight = m.weight(n * m.dz, self.plan.gravity[:, None]) + batch.top_sums * m.dx
        loss = m.surface_loss(batch.state)
        total = m.base_load(batch.state)
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(weight > 0, np.abs(total + loss - weight) / weight, 0.0)
            lost = np.where(weight > 0, np.abs(loss) / weight, 0.0)
        t = tally[key("conservation", di)]
        t.values = np.maximum(t.values, rel.max(axis=1))
        u = tally[key("surface_loss", di)]
        u.values = np.maximum(u.values, lost.max(axis=1))

    def finalize(self, total, blocks):
        nd = len(self.depths)
        wt, wsum = (("rho pi (c z)^2 z / 3", "pi sum_i |x_i| szz_i dx") if self.model.cone
                    else ("rho c z^2", "sum_i szz_i dx"))
        worst = np.stack([total[key("conservation", di)].values for di in range(nd)])
        lost = np.stack([total[key("surface_loss", di)].values for di in range(nd)])
        cols = ", ".join(self.channels)
        dc = ("depth", "channel")
        q = {**self.axes(),
             "conservation": Quantity(worst, "1", f"worst relative error of {wsum} + "
                                      f"surface_loss = {wt} (+ the point force F) over realisations (rows: depths, "
                                      f"columns: channels {cols})", dims=dc),
             "surface_loss": Quantity(lost, "1", "largest weight removed at the free surfaces, "
                                      f"relative to {wt}, over realisations", dims=dc)}
        rows = [Row("conservation (E7): worst relative error", float(worst.max()),
                    note=f"load + surface loss = {wt}{' (+ the point force F)' if self.plan.scene.load.point else ''}; "
                         "round-off ~1e-15"),
                Row(f"surface loss / ({wt}): worst", float(lost.max()),
                    note="O(dx): the scheme's smearing past the free surfaces")]
        return self.section(q, {"channels": list(self.channels)}, rows)
