"""Sandpiles through the engine (issue 8): the numba kernel against its numpy twin
(reference/pile.py), the closed forms of docs/physics.md section 7.4 under grid refinement with the
measured order, conservation of the pile's weight per realisation (E7), disorder, rank
invariance under mpirun, validation, and the plot script."""
import math
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import assert_files_identical, mcwave, run_in_process, scene_text

from mcwave.errors import SceneError
from mcwave.models import pile as pm
from mcwave.plan import Batch, Plan, prepare
from mcwave.reference.pile import march_wedge
from mcwave.scene import parse_scene
from mcwave.theory.pile_numerics import fit_order, solve_wedge

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CLOSURES = {
    "bcc": 'closure = "bcc"\nslip_plane = true',
    "fpa": 'closure = "fpa"',
    "osl_dip": 'closure = "osl"\nmu = -0.5\nc0sq = 0.4',
    "osl_peak": 'closure = "osl"\nmu = 0.4\nc0sq = 0.3',
}

# Observed L1 orders of the engine's base profile against the closed form (depth 25..200
# layers, i.e. 50..800 cells across the base, phi = 30 deg), measured when this was written;
# the same as theory/pile_numerics.py's solve_wedge (tests/test_pile.py), as the kernel is its twin:
#   MC limiter:   bcc 1.73/1.71, fpa 1.38/1.44, osl_dip 1.49/1.56, osl_peak 1.73/1.66 (szz/sxz)
#   first order:  bcc 1.01/1.08, fpa 0.88/0.88, osl_dip 0.91/0.91, osl_peak 0.99/1.00
ORDER_BOUNDS = {"mc": (1.3, 2.1), "none": (0.8, 1.2)}


def pile_model(closure, extra=""):
    return f'kind = "pile"\nphi = 30.0\n{CLOSURES[closure]}\n{extra}'


def min_width(model, depth):
    """The narrowest width a pile scene accepts: the base plus PAD cells each side."""
    s = parse_scene(scene_text(model, lattice=f"width = 131072\ndepth = {depth}", load="gravity = 1.0",
                               observables="profile = true", ensemble="realisations = 1"))
    m = Plan(s).model
    return 2 * (math.ceil(m.spec.c * m.height / m.dx - 1e-9) + pm.PAD)


def pile_scene(model, depth, path, width=None, depths=None, ensemble="realisations = 1",
               observables="profile = true", rho=1.0):
    width = width or min_width(model, depth)
    depths = depths or [depth]
    return parse_scene(scene_text(model, lattice=f"width = {width}\ndepth = {depth}",
                                  load=f"gravity = {rho}",
                                  observables=f"depths = {list(depths)}\n{observables}",
                                  ensemble=ensemble, output=str(path)))


def run_kernel(model, B, rid0, segments, n):
    """The engine's kernel for one channel from the apex to layer n, in segments."""
    state = model.new_state(1, B)
    bounds = list(segments) + [n]
    for a, b in zip(bounds[:-1], bounds[1:]):
        model.advance(state, np.array([model.rho]), rid0, a, b)
    return state


# ----------------------------------------------------------------------------- kernel = numpy


@pytest.mark.parametrize("closure", sorted(CLOSURES))
@pytest.mark.parametrize("limiter", ["mc", "none", "superbee", "minmod", "vanleer"])
def test_kernel_equals_numpy_solver_without_noise(closure, limiter, tmp_path):
    """The numba kernel and reference/pile.py's march on the same grid: the same bits."""
    s = pile_scene(pile_model(closure, f'limiter = "{limiter}"\ncourant = 0.85\ndx = 0.7'), 47,
                   tmp_path / "k.h5", rho=1.3)
    m = Plan(s).model
    P, S, loss = run_kernel(m, 1, 0, (0, 9, 30), 47)[:3]
    sp = s.model
    Pn, Sn, ln = march_wedge(sp.c, sp.c0sq, sp.mu, 1.3, m.dx, m.dz, 47, m.L,
                             limiter=None if limiter == "none" else limiter)
    assert np.array_equal(P[0], Pn) and np.array_equal(S[0], Sn)
    assert loss[0, 0] == pytest.approx(ln[0], rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("ell,tau,width", [(4, 3, 0), (5, 1, 2), (7, "frozen", 6)])
def test_kernel_equals_numpy_solver_with_noise(ell, tau, width, tmp_path):
    """With a random c0^2 the kernel and the numpy march see the same medium (the numpy twin
    of the counter-based draw) and give the same bits, for any width (not a multiple of ell)."""
    tau_text = '"frozen"' if tau == "frozen" else tau
    model = pile_model("fpa", f"courant = 0.8\nnoise = {{amplitude = 0.5, ell = {ell}, tau = {tau_text}}}")
    s = pile_scene(model, 40, tmp_path / "k.h5", width=min_width(model, 40) + width)
    m = Plan(s).model
    B, rid0 = 6, 13
    P, S, loss = run_kernel(m, B, rid0, (0, 4, 21), 40)[:3]
    t = 0 if tau == "frozen" else tau

    def c0sq_at(step):
        return s.model.c0sq * pm.noise_np(m.medium_key, step // t if t else 0, m.L, ell, rid0, B, 0.5)

    Pn, Sn, ln = march_wedge(s.model.c, s.model.c0sq, s.model.mu, 1.0, m.dx, m.dz, 40, m.L,
                             c0sq_at=c0sq_at)
    assert np.array_equal(P[0], Pn) and np.array_equal(S[0], Sn)
    np.testing.assert_allclose(loss[0], ln, rtol=1e-12, atol=1e-14)
    # the medium does differ between realisations and from the clean pile
    clean = march_wedge(s.model.c, s.model.c0sq, s.model.mu, 1.0, m.dx, m.dz, 40, m.L)[0][:, 0]
    assert np.min(np.abs(P[0] - clean[:, None]).max(axis=0)) > 1e-3
    assert np.max(np.abs(P[0, :, 0] - P[0, :, 1])) > 1e-3


def test_engine_equals_solve_wedge_on_its_grid(tmp_path):
    """c = 2, c0 = 0.5, courant 0.5: dz = dx = 1, and a depth of 60 layers puts the base on
    exactly 240 cells, solve_wedge's grid for (z = 60, nx = 240, cfl = 0.5, pad = 3)."""
    s = pile_scene('kind = "pile"\nc = 2.0\nclosure = "bcc"\nc0 = 0.5\ncourant = 0.5', 60,
                   tmp_path / "w.h5", width=246, depths=[60])
    q = run_in_process(s)[2][0].quantities
    x, szz, sxz, info = solve_wedge(2.0, 0.5, 0.0, 1.0, 60.0, 240, cfl=0.5, return_info=True)
    assert info["steps"] == 60 and info["dx"] == 1.0
    np.testing.assert_array_equal(q["x"].data[3:-3], x)
    np.testing.assert_allclose(q["szz"].data[0, 3:-3], szz, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(q["sxz"].data[0, 3:-3], sxz, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- closed forms


def refinement(closure, limiter, tmp_path, depths=(25, 50, 100, 200)):
    out = []
    for D in depths:
        s = pile_scene(pile_model(closure, f'limiter = "{limiter}"'), D, tmp_path / f"r{D}.h5",
                       depths=[D // 2, D], ensemble="realisations = 2\nblock = 1")
        out.append(run_in_process(s)[2][0].quantities)
    return out


@pytest.mark.parametrize("closure", sorted(CLOSURES))
@pytest.mark.parametrize("limiter", ["mc", "none"])
def test_engine_converges_to_closed_form_with_measured_order(closure, limiter, tmp_path):
    """The L1 error of the base profile against the closed-form cell averages falls at every
    refinement with the measured order; the weight of the pile is on the base."""
    qs = refinement(closure, limiter, tmp_path)
    h = [1.0 / q["depth"].data[-1] for q in qs]            # dx / H
    for name in ("l1_szz", "l1_sxz"):
        e = np.array([q[name].data[-1] for q in qs])
        assert np.all(np.diff(e) < 0), (name, e)
        lo, hi = ORDER_BOUNDS[limiter]
        assert lo < fit_order(h, e) < hi, (name, fit_order(h, e), e)
    finest = qs[-1]
    assert finest["l1_szz"].data[-1] < (2e-3 if limiter == "mc" else 2e-2)
    for q in qs:
        load, loss, weight = q["load"].data, q["surface_loss"].data, q["load_exact"].data
        np.testing.assert_allclose(load + loss, weight, rtol=1e-13)   # E7, to round-off
        dxi = q["xi"].data[:, 1] - q["xi"].data[:, 0]                # dx / (c z)
        assert np.all(loss / weight < 0.05 * dxi)                    # the surface loss is O(dx)
        assert np.all(q["szz"].stderr == 0)                          # deterministic


def test_profile_shapes_flat_top_dip_and_peak(tmp_path):
    """BCC flat top, FPA centre value rho z (1 - sin phi) and maximum on x = z tan(pi/4 - phi/2),
    the OSL dip (mu < 0) with its maximum on the apex ray and the central peak (mu > 0)."""
    phi = math.radians(30.0)
    out = {}
    for closure in CLOSURES:
        s = pile_scene(pile_model(closure), 200, tmp_path / f"{closure}.h5")
        out[closure] = run_in_process(s)[2][0].quantities
    q = out["bcc"]
    c, c0 = 1 / math.tan(phi), math.sqrt(1 / (1 + 2 * math.tan(phi) ** 2))
    z, xi, szz = q["z"].data[0], q["xi"].data[0], q["szz"].data[0]
    top = np.abs(xi) < 0.8 * c0 / c
    np.testing.assert_allclose(szz[top], z * c / (c + c0), rtol=3e-3)
    assert q["centre"].data[0] == pytest.approx(z * c / (c + c0), rel=1e-4)
    assert q["dip"].data[0] < 2e-3                        # flat: no dip beyond the limiter's overshoot
    q = out["fpa"]
    z = q["z"].data[0]
    assert q["centre"].data[0] == pytest.approx(z * (1 - math.sin(phi)), rel=1e-3)
    assert q["centre_exact"].data[0] == pytest.approx(z * (1 - math.sin(phi)), rel=1e-12)
    assert q["peak_xi"].data[0] == pytest.approx(math.tan(math.pi / 4 - phi / 2) / c, abs=0.01)
    assert q["dip"].data[0] == pytest.approx(0.4, abs=0.01)       # 1 - (1/2)/(5/6) at 30 deg
    q = out["osl_dip"]
    assert 0.2 < q["dip"].data[0] < q["dip_exact"].data[0] + 1e-3
    assert q["peak_xi"].data[0] == pytest.approx(q["peak_xi_exact"].data[0], abs=0.02)
    q = out["osl_peak"]
    assert q["dip"].data[0] == 0.0 and q["peak_xi"].data[0] == 0.0
    assert q["centre"].data[0] == pytest.approx(q["centre_exact"].data[0], rel=2e-3)
    for closure, q in out.items():
        # szz even, sxz odd (the scheme is mirror-symmetric), no tension without noise
        szz, sxz = q["szz"].data[0], q["sxz"].data[0]
        np.testing.assert_allclose(szz, szz[::-1], atol=1e-12 * szz.max())
        np.testing.assert_allclose(sxz, -sxz[::-1], atol=1e-12 * szz.max())
        assert q["negative_fraction"].data[0] == 0.0, closure


# ----------------------------------------------------------------------------- disorder


def disordered(tmp_path, name="d.h5", realisations=256, batch=64, eps=0.5, extra_obs=""):
    model = pile_model("fpa", f"courant = 0.8\nnoise = {{amplitude = {eps}, ell = 8, tau = 18}}")
    return pile_scene(model, 120, tmp_path / name, depths=[60, 120],
                      ensemble=f"realisations = {realisations}\nblock = 64\nbatch = {batch}\nseed = 9",
                      observables="profile = true" + extra_obs)


def test_E7_weight_of_each_disordered_pile(tmp_path):
    """Per realisation: sum_i szz_i dx + surface loss = rho c z^2 to round-off, whatever the
    medium; the run's own diagnostic says so."""
    s = disordered(tmp_path)
    plan = Plan(s)
    m = plan.model
    batch = Batch(plan, 100, 16)
    plan.load_top(batch)
    for n0, n1 in ((0, 37), (37, 120)):
        m.advance(batch.state, plan.gravity, 100, n0, n1)
        P, loss = batch.state[0][0], m.surface_loss(batch.state)[0]
        weight = s.model.c * (n1 * m.dz) ** 2
        np.testing.assert_allclose(P.sum(axis=0) * m.dx + loss, weight, rtol=1e-13)
        assert np.all(loss < 1e-3 * weight)
    sections = run_in_process(s)[2]
    diag = {sec.name: sec for sec in sections}["diagnostics"].quantities
    assert diag["conservation"].data.max() < 1e-13


def test_disordered_ensemble_mean_fluctuations_negative_stress(tmp_path):
    """Random c0^2: the mean profile stays near the same scheme without noise (the shift is
    second order in eps), single piles fluctuate, tension appears, mostly near the axis where
    FPA's inward rays meet, and the result does not depend on the batch size."""
    results = {}
    for eps in (0.25, 0.5):
        results[eps] = run_in_process(disordered(tmp_path, f"e{eps}.h5", realisations=512, eps=eps))[2]
    q = results[0.5][0].quantities
    diff = {eps: r[0].quantities["l1_szz_clean"].data[-1] for eps, r in results.items()}
    assert diff[0.5] < 0.05
    assert 2.0 < diff[0.5] / diff[0.25] < 8.0                        # ~ eps^2
    z = q["z"].data[-1]
    h = q["x"].data.size // 2
    assert np.all(q["szz_std"].data[-1, h - 20:h + 20] > 0.1 * z)    # O(1) fluctuations
    assert 0.0 < q["negative_fraction"].data[-1] < 0.1
    freq = q["negative_frequency"].data[-1]
    assert freq[h - 2:h + 2].mean() > 5 * freq.mean()                # concentrated on the axis
    assert q["centre"].stderr[-1] > 0 and np.isfinite(q["dip"].stderr[-1])
    other = run_in_process(disordered(tmp_path, "b.h5", realisations=512, batch=5))[2]
    for name, quantity in q.items():
        assert np.array_equal(quantity.data, other[0].quantities[name].data, equal_nan=True), name


def test_negative_observable_counts_inside_the_pile(tmp_path):
    """`negative = true` on a pile counts the same sites as the profile: the pile's cells."""
    s = disordered(tmp_path, realisations=128, extra_obs="\nnegative = true")
    by = {sec.name: sec.quantities for sec in run_in_process(s)[2]}
    np.testing.assert_array_equal(by["negative"]["body_stress"].data,
                                  by["profile"]["negative_fraction"].data)


def runs_on_one_and_two_ranks(scene, tmp_path):
    """The scene (writing result.h5) under mpirun -n 1 and -n 2: the two files, asserted identical."""
    (tmp_path / "scene.toml").write_text(scene.text.replace(str(tmp_path / "result.h5"), "result.h5"))
    files = []
    for n in (1, 2):
        d = tmp_path / f"np{n}"
        d.mkdir()
        r = mcwave(["run", "--quiet", str(tmp_path / "scene.toml")], cwd=d, np_=n)
        assert r.returncode == 0, r.stderr
        files.append(str(d / "result.h5"))
    assert_files_identical(*files)
    return files


@pytest.mark.mpi
def test_disordered_pile_rank_invariance(tmp_path):
    """A disordered pile ensemble under mpirun -n 1 and -n 2: the same bits."""
    files = runs_on_one_and_two_ranks(
        disordered(tmp_path, "result.h5", realisations=320, batch=24, extra_obs="\nnegative = true"), tmp_path)
    with h5py.File(files[1], "r") as f:
        assert f.attrs["n_ranks"] == 2 and f.attrs["model"] == "pile"
        assert f["profile/negative_fraction"][-1] > 0
        assert f["diagnostics/conservation"][()].max() < 1e-13


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize("model,key", [
    ('kind = "pile"\nclosure = "bcc"\nslip_plane = true', "model.phi: give the repose angle"),
    ('kind = "pile"\nphi = 30.0\nc = 1.7\nclosure = "bcc"\nslip_plane = true', "model.phi: give"),
    ('kind = "pile"\nphi = 90.0\nclosure = "fpa"', "model.phi: must be < 90"),
    ('kind = "pile"\nphi = 30.0\nclosure = "bcc"', "model.c0: give exactly one of c0, c0sq"),
    ('kind = "pile"\nphi = 30.0\nclosure = "bcc"\nc0 = 0.5\nc0sq = 0.25', "model.c0: give exactly one"),
    ('kind = "pile"\nphi = 30.0\nclosure = "bcc"\nslip_plane = true\nmu = 0.1', "model.mu: only for"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\nc0 = 1.0', "model.c0: closure \"fpa\" fixes"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\nmu = -1.0', "model.mu: closure \"fpa\" fixes"),
    ('kind = "pile"\nphi = 30.0\nclosure = "osl"\nc0sq = 0.3', "model.mu: missing"),
    ('kind = "pile"\nphi = 30.0\nclosure = "osl"\nmu = 2.0\nslip_plane = true', "model.mu: no slip-plane"),
    ('kind = "pile"\nphi = 30.0\nclosure = "bcc"\nc0 = 2.0', "model.c0: the wedge is ill-posed"),
    ('kind = "pile"\nphi = 30.0\nclosure = "osl"\nmu = 1.6\nc0sq = 0.3', "model.c0sq: the wedge is ill-posed"),
    ('kind = "pile"\nphi = 30.0\nclosure = "bcc"\nslip_plane = false', "model.slip_plane: false"),
    ('kind = "pile"\nphi = 30.0\nclosure = "mohr"', "model.closure"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\nlimiter = "fancy"', "model.limiter"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\nnoise = {amplitude = 1.0}', "model.noise.amplitude: must be < 1"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\nnoise = {amplitude = 0.5}', "model.courant: CFL violated"),
    ('kind = "pile"\nphi = 60.0\nclosure = "bcc"\nc0 = 0.5\ncourant = 0.5\nnoise = {amplitude = 0.9}',
     "model.noise.amplitude: where c0^2 (1 + eps)"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\nhoop = "radial"', "model.hoop: the hoop-stress closure is for"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\ngeometry = "sphere"', "model.geometry"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\ngeometry = "cone"\nhoop = "levy"', "model.hoop"),
    ('kind = "pile"\nphi = 30.0\nclosure = "fpa"\ngeometry = "cone"\ncourant = 0.8\nnoise = {amplitude = 0.1}',
     "model.noise.amplitude: a disordered cone needs hoop = \"radial\""),
    ('kind = "pile"\nphi = 30.0\nclosure = "bcc"\nc0sq = 0.5\ngeometry = "cone"\ncourant = 0.8\n'
     'noise = {amplitude = 0.1}', "model.noise.amplitude: a disordered cone needs hoop"),
])
def test_bad_pile_models_name_the_key(model, key):
    with pytest.raises(SceneError) as e:
        prepare(parse_scene(scene_text(model, lattice="width = 600\ndepth = 100", load="gravity = 1.0",
                                       observables="profile = true"), source="bad.toml"))
    assert key in str(e.value) and "\n" not in str(e.value), str(e.value)


@pytest.mark.parametrize("lattice,load,observables,key", [
    ("width = 100\ndepth = 100", "gravity = 1.0", "profile = true", "lattice.width: 100 does not cover"),
    ("width = 601\ndepth = 100", "gravity = 1.0", "profile = true", "lattice.width: 601 must be even"),
    ("width = 600\ndepth = 100", "gravity = 0.0", "profile = true", "observables.profile: needs the pile's weight"),
    ("width = 600\ndepth = 100", "gravity = 1.0\npoint = 1.0\npoint_width = 2.0", "response = true",
     "load.point_width: a pile's point force is not spread"),
    ("width = 600\ndepth = 100", "gravity = 1.0\noverload = {dist = \"fixed\", value = 1.0}",
     "profile = true", "load.overload: a pile"),
    ("width = 600\ndepth = 100", "gravity = 1.0", "response = true", "observables.response: needs a point load"),
    ("width = 600\ndepth = 100", "gravity = 1.0", "histogram = true", "observables.histogram: not available"),
    ("width = 600\ndepth = 100", "gravity = 1.0", "depths = [2, 100]\nprofile = true", "observables.depths"),
])
def test_bad_pile_scenes_name_the_key(lattice, load, observables, key):
    with pytest.raises(SceneError) as e:
        prepare(parse_scene(scene_text(pile_model("fpa"), lattice=lattice, load=load, observables=observables),
                            source="bad.toml"))
    assert key in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_profile_needs_a_pile():
    with pytest.raises(SceneError, match="observables.profile: not available for model.kind = 'wave'"):
        prepare(parse_scene(scene_text('kind = "wave"', load="gravity = 1.0", observables="profile = true")))


# ----------------------------------------------------------------------------- jobs and plot


def test_pile_jobs_are_valid():
    from mcwave.scene import load_scene

    for name in ("bcc", "fpa", "osl_dip", "osl_peak", "disordered", "osl_point", "osl_flank"):
        s = load_scene(os.path.join(ROOT, "jobs", f"pile_{name}.toml"))
        assert s.kind == "pile" and s.observables.profile
    assert load_scene(os.path.join(ROOT, "jobs", "pile_disordered.toml")).model.noise > 0


def test_plot_script_draws_profiles_over_closed_forms(tmp_path):
    files = []
    for closure, extra in (("bcc", ""), ("fpa", "courant = 0.8\nnoise = {amplitude = 0.3, ell = 8, tau = 18}")):
        s = pile_scene(pile_model(closure, extra), 80, tmp_path / f"{closure}.h5", depths=[40, 80],
                       ensemble="realisations = 32\nblock = 16")
        run_in_process(s)
        files.append(str(tmp_path / f"{closure}.h5"))
    out = tmp_path / "comp.png"
    r = subprocess.run([sys.executable, os.path.join(ROOT, "analysis", "plot_pile.py"), *files,
                        "-o", str(out), "--depth", "40", "--ife"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(out)
    with open(out, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(out) > 20000


# ----------------------------------------------------------------------------- cones (issue 18)


def test_plot_script_draws_cones_wedges_and_the_yield_map(tmp_path):
    files = []
    for name, model in (("w", pile_model("bcc")), ("c", cone_model("fpa"))):
        s = pile_scene(model, 60, tmp_path / f"{name}.h5", width=min_width(pile_model("bcc"), 60))
        run_in_process(s)
        files.append(str(tmp_path / f"{name}.h5"))
    out = tmp_path / "cw.png"
    r = subprocess.run([sys.executable, os.path.join(ROOT, "analysis", "plot_pile.py"), *files, "-o", str(out),
                        "--yield"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(out) and os.path.getsize(out) > 20000


def cone_model(closure, hoop="uniaxial", extra=""):
    return pile_model(closure, f'geometry = "cone"\nhoop = "{hoop}"\n{extra}')


@pytest.mark.parametrize("closure,hoop,limiter,noise", [
    ("fpa", "uniaxial", "mc", ""), ("bcc", "radial", "none", ""), ("osl_dip", "uniaxial", "superbee", ""),
    ("bcc", "radial", "mc", "noise = {amplitude = 0.4, ell = 4, tau = 3}"),
    ("fpa", "radial", "vanleer", 'noise = {amplitude = 0.3, ell = 5, tau = "frozen"}')])
def test_cone_kernel_equals_numpy_march(closure, hoop, limiter, noise, tmp_path):
    """The cone through the numba kernel and reference/pile.py's march: the same bits, and
    pi (sum_i |x| szz dx + surface loss) = rho pi (c z)^2 z / 3 per realisation to round-off."""
    model = cone_model(closure, hoop, f'limiter = "{limiter}"\ncourant = 0.8\n{noise}')
    s = pile_scene(model, 40, tmp_path / "k.h5", rho=1.3, width=min_width(model, 40) + 6)
    m = Plan(s).model
    B, rid0 = 3, 5
    P, S, loss = run_kernel(m, B, rid0, (0, 7), 40)[:3]
    sp = s.model
    kw = {}
    if sp.noise > 0:
        t = sp.tau
        kw["c0sq_at"] = lambda n: sp.c0sq * pm.noise_np(m.medium_key, n // t if t else 0, m.L, sp.ell, rid0, B,
                                                        sp.noise)
    Pn, Sn, ln = march_wedge(sp.c, sp.c0sq, sp.mu, 1.3, m.dx, m.dz, 40, m.L,
                             limiter=None if limiter == "none" else limiter, geometry="cone", hoop=hoop, **kw)
    assert np.array_equal(P[0], np.broadcast_to(Pn, P[0].shape))
    assert np.array_equal(S[0], np.broadcast_to(Sn, S[0].shape))
    state = run_kernel(m, B, rid0, (0, 7), 40)
    np.testing.assert_allclose(m.base_load(state)[0] + m.surface_loss(state)[0], m.weight(40 * m.dz), rtol=1e-13)
    assert np.all(m.surface_loss(state)[0] < 1e-3 * m.weight(40 * m.dz))


# Observed L1 orders of the cone's base profile against the self-similar solution (depths 25..200,
# phi = 30 deg), measured when this was written (szz/sxz):
#   MC limiter:   fpa uniaxial 1.60/1.74, fpa radial 1.67/1.76, bcc uniaxial 1.75/1.75,
#                 bcc radial 1.75/1.77, osl_dip uniaxial 1.76/1.79, osl_dip radial 1.78/1.79
#   first order:  fpa uniaxial 0.99/0.96, fpa radial 0.94/0.93, bcc uniaxial 1.06/1.04,
#                 bcc radial 1.07/1.07, osl_dip 1.00/0.98 and 0.97/0.98
# MUSCL-Hancock with the geometric source in its predictor: the wedge's orders. The centre value,
# read off the two cells beside the axis (where the slopes are not limited but set to zero),
# converges at first order: relative error 1.3e-2, 6.7e-3, 3.4e-3 for fpa uniaxial at depths
# 50, 100, 200 (1.9e-3 at 25 by a cancellation); 8.0e-4, 4.2e-4, 2.7e-4 for bcc uniaxial.
CONE_ORDER = {"mc": (1.45, 2.0), "none": (0.85, 1.2)}


@pytest.mark.parametrize("closure,hoop,limiter", [("fpa", "uniaxial", "mc"), ("bcc", "radial", "mc"),
                                                  ("bcc", "uniaxial", "mc"), ("osl_dip", "uniaxial", "none")])
def test_cone_converges_to_the_similarity_solution(closure, hoop, limiter, tmp_path):
    """The cone's L1 error against the scipy solution falls at every refinement with the measured
    order; the FPA centre value approaches rho z (1 - sin phi); the base carries rho pi (c z)^2 z / 3."""
    qs = []
    for D in (25, 50, 100, 200):
        s = pile_scene(cone_model(closure, hoop, f'limiter = "{limiter}"'), D, tmp_path / f"r{D}.h5",
                       depths=[D // 2, D], ensemble="realisations = 2\nblock = 1")
        qs.append({sec.name: sec.quantities for sec in run_in_process(s)[2]})
    h = [1.0 / q["profile"]["depth"].data[-1] for q in qs]
    for name in ("l1_szz", "l1_sxz"):
        e = np.array([q["profile"][name].data[-1] for q in qs])
        assert np.all(np.diff(e) < 0), (name, e)
        lo, hi = CONE_ORDER[limiter]
        assert lo < fit_order(h, e) < hi, (name, fit_order(h, e), e)
    centre = np.array([abs(q["profile"]["centre"].data[-1] / q["profile"]["centre_exact"].data[-1] - 1)
                       for q in qs])[1:]
    assert np.all(np.diff(centre) < 0) and centre[-1] < (6e-3 if limiter == "mc" else 1e-2), centre
    assert fit_order(h[1:], centre) > 0.6
    p = qs[-1]["profile"]
    if closure == "fpa":
        z = p["z"].data[-1]
        assert p["centre_exact"].data[-1] == pytest.approx(z * (1 - math.sin(math.radians(30.0))), rel=1e-10)
        assert p["dip"].data[-1] == pytest.approx(p["dip_exact"].data[-1], abs=0.01)
        assert p["peak_xi"].data[-1] == pytest.approx(p["peak_xi_exact"].data[-1], abs=0.01)
    for q in qs:
        np.testing.assert_allclose(q["profile"]["load"].data + q["profile"]["surface_loss"].data,
                                   q["profile"]["load_exact"].data, rtol=1e-13)
        assert q["diagnostics"]["conservation"].data.max() < 1e-13
    # the yield map: Y of the mean stresses approaches the closed form's (Y is a ratio of stresses
    # that vanish at the surface: compared away from it); at the slip plane (bcc, fpa) Y < 1 inside
    body = np.abs(p["xi"].data[-1]) < 0.9
    assert np.nanmax(np.abs(p["yield"].data[-1] - p["yield_exact"].data[-1])[body]) < 0.02
    assert (np.nanmax(p["yield_exact"].data[-1]) < 1.0) == (closure != "osl_dip")
    assert p["plastic_edge"].data[-1] == pytest.approx(p["plastic_edge_exact"].data[-1], abs=0.03)


def test_wedge_yield_map_at_the_slip_plane(tmp_path):
    """BCC at the slip plane in the wedge: Y = 1 in the wings |x| >= c0 z, the plastic zone's
    edge on the apex ray (the seed's figure comp, inset)."""
    s = pile_scene(pile_model("bcc"), 200, tmp_path / "w.h5")
    q = run_in_process(s)[2][0].quantities
    c, c0 = 1 / math.tan(math.radians(30.0)), math.sqrt(0.6)
    dxi = q["xi"].data[0, 1] - q["xi"].data[0, 0]
    assert q["plastic_edge_exact"].data[0] == pytest.approx(c0 / c, abs=3 * dxi)    # Y >= 1 - tol a few cells in
    assert q["plastic_edge"].data[0] == pytest.approx(c0 / c, abs=0.03)
    xi, Y = q["xi"].data[0], q["yield_exact"].data[0]
    wing = (np.abs(xi) > c0 / c + 0.01) & (np.abs(xi) < 0.99)
    np.testing.assert_allclose(Y[wing], 1.0, rtol=1e-9)
    assert np.all(Y[np.abs(xi) < c0 / c - 0.01] < 1.0)


def disordered_cone(tmp_path, name="d.h5", realisations=128, batch=24, closure="fpa", hoop="radial"):
    model = cone_model(closure, hoop, "courant = 0.8\nnoise = {amplitude = 0.5, ell = 8, tau = 18}")
    return pile_scene(model, 120, tmp_path / name, depths=[60, 120],
                      ensemble=f"realisations = {realisations}\nblock = 32\nbatch = {batch}\nseed = 11",
                      observables="profile = true\nnegative = true")


@pytest.mark.parametrize("closure,hoop", [("fpa", "radial"), ("bcc", "radial")])
def test_disordered_cone_mean_fluctuations(closure, hoop, tmp_path):
    """Random c0^2 in the cone: exact weight per pile, the mean near the same scheme without
    noise, O(1) fluctuations, and the numbers do not depend on the batch size."""
    secs = {sec.name: sec.quantities
            for sec in run_in_process(disordered_cone(tmp_path, closure=closure, hoop=hoop))[2]}
    q = secs["profile"]
    assert secs["diagnostics"]["conservation"].data.max() < 1e-13
    assert q["l1_szz_clean"].data[-1] < 0.05
    h = q["x"].data.size // 2
    assert np.all(q["szz_std"].data[-1, h - 10:h + 10] > 0.05 * q["z"].data[-1])
    assert q["centre"].stderr[-1] > 0
    other = {sec.name: sec.quantities
             for sec in run_in_process(disordered_cone(tmp_path, "b.h5", batch=7, closure=closure, hoop=hoop))[2]}
    for name, quantity in q.items():
        assert np.array_equal(quantity.data, other["profile"][name].data, equal_nan=True), name


@pytest.mark.mpi
def test_disordered_cone_rank_invariance(tmp_path):
    """A disordered cone under mpirun -n 1 and -n 2: the same bits."""
    files = runs_on_one_and_two_ranks(disordered_cone(tmp_path, "result.h5", realisations=96, batch=16), tmp_path)
    with h5py.File(files[1], "r") as f:
        assert f.attrs["n_ranks"] == 2 and f.attrs["model_geometry"] == "cone"
        assert f["diagnostics/conservation"][()].max() < 1e-13


def test_cone_jobs_are_valid_and_wedge_files_keep_their_attributes(tmp_path):
    from mcwave.scene import load_scene
    from mcwave.store import scene_attrs

    for name, closure in (("fpa", "fpa"), ("bcc", "bcc")):
        s = load_scene(os.path.join(ROOT, "jobs", f"pile_cone_{name}.toml"))
        assert s.model.geometry == "cone" and s.model.hoop == "uniaxial" and s.model.closure == closure
        assert scene_attrs(s)["model_geometry"] == "cone"
    attrs = scene_attrs(load_scene(os.path.join(ROOT, "jobs", "pile_fpa.toml")))
    assert "model_geometry" not in attrs and "model_hoop" not in attrs
