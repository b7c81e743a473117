"""`mcwave check`: verdict logic, the built-in check scenes, estimators against theory on
synthetic tallies, and small end-to-end runs (the quick suite itself is marked slow)."""
import math
import os

import h5py
import numpy as np
import pytest
from conftest import mcwave

from mcwave import check as C
from mcwave import theory as T
from mcwave.errors import RunError
from mcwave.scene import load_scene, parse_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ---- verdicts


def test_z_score():
    assert C.z_score(1.3, 0.1, 1.0) == pytest.approx(3.0)
    assert C.z_score(1.0, 0.3, 1.4, 0.4) == pytest.approx(-0.8)
    assert C.z_score(1.0, 0.0, 1.0) == 0.0
    assert C.z_score(1.0, 0.0, 2.0) == -math.inf
    assert math.isnan(C.z_score(math.nan, 0.1, 1.0))
    assert math.isnan(C.z_score(1.0, math.nan, 1.0))


def test_verdicts():
    assert C.verdict(2.99) == C.AGREES and C.verdict(-2.99) == C.AGREES
    assert C.verdict(3.0) == C.DISAGREES and C.verdict(-7.0) == C.DISAGREES
    assert C.verdict(math.inf) == C.DISAGREES
    assert C.verdict(math.nan) == C.DISAGREES           # an estimate that could not be formed
    assert C.verdict(0.1, valid=False) == C.OUTSIDE
    assert C.verdict(50.0, valid=False) == C.OUTSIDE
    assert C.verdict(0.0, has_theory=False) == C.MEASURED


def test_row_verdicts():
    r = C.Row("c", "q", 1.05, 0.01, 1.0)
    assert r.zscore == pytest.approx(5.0) and r.verdict == C.DISAGREES
    assert C.Row("c", "q", 1.02, 0.01, 1.0).verdict == C.AGREES
    assert C.Row("c", "q", 1.05, 0.01, 1.0, valid=False).verdict == C.OUTSIDE
    assert C.Row("c", "q", 0.3, 0.01, role="measurement").verdict == C.MEASURED
    assert C.Row("c", "q", 9.0, math.nan, 0.0, z=0.5).verdict == C.AGREES


def test_look_elsewhere_z():
    # the typical maximum of m values is no evidence; a max that beats m-fold odds is
    assert C.look_elsewhere_z(1.0, 200) == 0.0
    assert C.look_elsewhere_z(3.0, 1) == pytest.approx(3.0, rel=1e-6)
    assert 0 < C.look_elsewhere_z(3.5, 100) < 3.0
    assert C.look_elsewhere_z(6.0, 100) > 5.0
    rs = np.random.default_rng(1)
    z = [C.look_elsewhere_z(np.abs(rs.standard_normal(150)).max(), 150) for _ in range(400)]
    assert np.mean(np.array(z) >= 3) < 0.02       # calibrated: ~0.3% false alarms


# ---- scenes


@pytest.mark.parametrize("name", C.template_names())
def test_check_scenes_parse(name):
    s = load_scene(os.path.join(ROOT, "jobs", "checks", name))       # through the jobs/checks link
    assert s.ensemble.realisations >= 1


def test_templates_roundtrip_through_the_writer():
    for name in C.template_names():
        d = C.load_template(name)
        text = C.dump_scene(d)
        a = parse_scene(text)
        b = load_scene(os.path.join(C.templates_dir(), name))
        assert ((a.model, a.lattice, a.load, a.observables, a.ensemble)
                == (b.model, b.lattice, b.load, b.observables, b.ensemble))


@pytest.mark.parametrize("mode", ["quick", "full"])
def test_every_check_builds_valid_scenes(mode, tmp_path):
    labels = []
    for c in C.SUITE:
        for lab, template, changes in c.scenes(mode):
            s = C.make_scene(template, lab, str(tmp_path), changes, 1.0 if mode == "quick" else C.FULL_FACTOR)
            assert s.output == os.path.join(str(tmp_path), lab + ".h5")
            labels.append(lab)
    assert len(labels) == len(set(labels))


def test_check_scenes_have_the_depths_their_analyses_need(tmp_path):
    from mcwave.observables.response import Response
    from mcwave.plan import Plan

    # Richardson in depth needs j, 4j, 16j
    j = C.make_scene("qmodel_histogram.toml", "x", str(tmp_path)).observables.depths
    assert list(j) == [j[0], 4 * j[0], 16 * j[0]]
    # the headline ray-speed window of every wave sweep starts past the medium's transient
    for c in (C.SUITE[0], C.SUITE[1]):
        for lab, template, changes in c.scenes("full"):
            plan = Plan(C.make_scene(template, lab, str(tmp_path), changes))
            resp = next(o for o in plan.observables if isinstance(o, Response))
            s = plan.scene.model
            assert (resp.c_window[0] is not None
                    and resp.c_window[0] >= T.ray_transient(s.noise, s.courant, s.ell, s.tau))


def test_scale_rounds_to_whole_blocks(tmp_path):
    s = C.make_scene("wave_cR_block.toml", "x", str(tmp_path), {}, 0.1)
    assert s.ensemble.realisations % s.ensemble.block == 0 and s.ensemble.realisations >= s.ensemble.block


# ---- estimators on synthetic tallies (a theory's profiles stand in for a measurement)


def _wave_tallies(tmp_path, noise, depths, realisations=64, point_width=3.0):
    from mcwave.plan import Plan

    text = f"""
[model]
kind = "wave"
courant = 0.5
noise = {noise}
[lattice]
width = 256
depth = {depths[-1]}
[load]
point = 1.0
point_width = {point_width}
[observables]
depths = {list(depths)}
response = true
[ensemble]
realisations = {realisations}
block = {realisations}
batch = {realisations}
seed = 7
[output]
path = "{tmp_path / 'x.h5'}"
"""
    plan = Plan(parse_scene(text))
    tallies = plan.new_tallies()
    plan.run_batch(tallies, 0, realisations)
    return plan, next(o for o in plan.observables if o.name == "response"), tallies["response"]


def test_ray_speed_of_the_check_is_the_E10_identity(tmp_path):
    # per realisation M2[n+1] - 2 M2[n] + M2[n-1] = 2 r^2 (F + sum_i v s) (E10), so the first
    # differences of M2 = sum_i i^2 <G> at layers (n, n+1) give c^2/c0^2 averaged over the
    # layers n0+1 .. n1: the second-moment estimator on the window (n0 + 1, n1 + 1] must equal it
    depths = [10, 11, 40, 41]
    plan, resp, t = _wave_tallies(tmp_path, '{amplitude = 0.5, ell = 4, tau = "frozen"}', depths)
    m = plan.model
    x2 = (np.arange(m.L) - m.centre).astype(float) ** 2
    M2 = {n: x2 @ t[f"G@{di}"].mean for di, n in enumerate(depths)}
    e10 = (M2[41] - M2[40] - M2[11] + M2[10]) / (2 * 0.25 * 30)
    c = resp.speeds(t, [(11, 41)])[0] / m.c0
    assert c**2 == pytest.approx(e10, rel=1e-12)
    assert abs(c - 1) > 1e-3          # the noise did slow the rays


def test_ray_speed_without_noise_is_c0_whatever_the_load(tmp_path):
    for width in (0.0, 7.0):
        plan, resp, t = _wave_tallies(tmp_path, "{amplitude = 0.0}", [20, 50], 1, width)
        assert np.allclose(resp.speeds(t, [(0, 20), (20, 50), (0, 50)]), plan.model.c0, rtol=1e-12)


def test_block_truncation_estimate():
    # zero at zero noise, growing like eps^4, smaller for short-lived noise
    assert T.block_truncation(0.0, 0.5, 4, 4) == 0.0
    a, b = T.block_truncation(0.1, 0.5, 4, 4), T.block_truncation(0.2, 0.5, 4, 4)
    assert b / a == pytest.approx(16, rel=0.05)
    assert T.block_truncation(0.3, 0.5, 4, 2) < T.block_truncation(0.3, 0.5, 4, 4) < T.block_truncation(0.3, 0.5, 4, 16)


def test_richardson_and_its_residual():
    j = np.array([100.0, 400.0, 1600.0])
    # x_inf + A j^-1/2 + B j^-1: the residual estimate is exactly what is left over
    x = 1.5 + 0.7 / np.sqrt(j) - 3.0 / j
    deep, res = C.richardson(*x)
    assert deep - 1.5 == pytest.approx(3.0 / (8 * 100), rel=1e-9)      # -B/(8j), j the shallowest
    assert deep - res == pytest.approx(1.5, abs=1e-12)
    # a j^-3/2 term: the estimate is off only by that order
    x3 = x + 5.0 / j**1.5
    deep3, res3 = C.richardson(*x3)
    assert abs(deep3 - res3 - 1.5) < 5.0 / 100**1.5


def test_neighbour_mean_ignores_the_bin_itself():
    x = np.ones(9)
    x[4] = 100.0
    m = C.neighbour_mean(x, 2)
    assert m[4] == 1.0 and m[3] == pytest.approx((1 + 1 + 100 + 1) / 4)
    assert m[0] == 1.0                      # one-sided at the edge


def test_binned_limit_law():
    edges = np.linspace(0, 8, 161)
    assert np.allclose(C._binned_E1(edges) * 0.05, np.diff(1 - (1 + 2 * edges) * np.exp(-2 * edges)))
    assert (C._binned_E1(edges) * 0.05).sum() == pytest.approx(1 - 17 * math.exp(-16))


# ---- end to end


def _run_check(tmp_path, only, scale, extra=()):
    import argparse

    from mpi4py import MPI

    p = argparse.ArgumentParser()
    C.configure(p)
    out = str(tmp_path / "check.h5")
    args = p.parse_args(["--quick", "--only", only, "--scale", str(scale), "--output", out] + list(extra))
    return C.main(args, MPI.COMM_WORLD), out


def _plots(out, tmp_path):
    """The PNGs `mcwave plot` writes for a check file."""
    from mcwave.plot import save

    return save(out, str(tmp_path / "plots"))


def test_end_to_end_small_check_and_plots(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MCWAVE_PROGRESS_EVERY", "0.01")
    code, out = _run_check(tmp_path, "threeleg,correlation,white", 1 / 16, ["--progress"])
    captured = capsys.readouterr()
    text = captured.out
    assert "mcwave check (quick suite" in text and "threeleg" in text and "side peak" in text
    # progress into a file: plain lines naming the check and scene, the last one without an ETA
    lines = captured.err.splitlines()
    assert "\r" not in captured.err and any(line.startswith("check threeleg: ") for line in lines), captured.err
    assert all(line.startswith("check ") and "% " in line for line in lines), captured.err
    assert lines[-1].startswith("check (") and "ETA" not in lines[-1]
    rows = C.read_table(out)
    assert {r["check"] for r in rows} == {"threeleg", "correlation", "white"}
    for r in rows:
        assert r["verdict"] in (C.AGREES, C.DISAGREES, C.OUTSIDE, C.MEASURED)
    # exact theories at 1/16 of the quick statistics: these must agree
    # (threeleg: c_R and the peak speed for uniform and for bimodal p, the second moment;
    # white: c_R for uniform and for telegraph noise, the peak speed)
    exact = [r for r in rows if r["theory"].startswith(("E5", "E6", "E9", "exact"))]
    assert len(exact) == 11 and all(r["verdict"] == C.AGREES for r in exact), exact
    # the side-peak width^2: the rays' sum is refused for the leapfrog's dispersive rays, with the reason
    (w,) = [r for r in rows if r["quantity"].startswith("wave side peak width^2, n=")]
    assert w["verdict"] == C.OUTSIDE and "not Gaussian" in w["reason"], w
    assert code == (C.EXIT_DISAGREES if any(r["verdict"] == C.DISAGREES and r["role"] == "check" for r in rows) else 0)
    with h5py.File(out) as f:
        assert f.attrs["format"] == C.FORMAT and f.attrs["mode"] == "quick"
        assert "threeleg" in f["checks"] and "corr_qmodel" in f["checks/correlation"]
        assert os.path.exists(f["scenes/threeleg_cR"].attrs["result"])
    written = _plots(out, tmp_path)
    assert [os.path.basename(w) for w in written] == ["check-correlation.png"]
    assert os.path.getsize(written[0]) > 1000
    # a second run refuses to overwrite the check file without --force
    with pytest.raises(RunError, match="exists"):
        _run_check(tmp_path, "threeleg", 1 / 16)


def test_end_to_end_qmodel(tmp_path):
    code, out = _run_check(tmp_path, "qmodel", 1 / 4)
    rows = {(r["quantity"], r["theory"]): r for r in C.read_table(out)}
    # exact: <v^2> of the recursion at every depth, E4's variance n
    exact = [r for (q, t), r in rows.items() if t.startswith(("exact", "E4"))]
    assert len(exact) == 6 and all(r["verdict"] == C.AGREES for r in exact), exact
    # the P(v) row tests enough bins, and says how many of them it left out and why
    (p,) = [r for (q, t), r in rows.items() if q.startswith("P(v) Richardson")]
    assert p["verdict"] == C.AGREES, p
    # beta of P/v, the run's own depth extrapolation: E1's 1, unless its residual refuses it
    (b,) = [r for (q, t), r in rows.items() if q.startswith("beta of P(v)/v")]
    assert b["verdict"] == C.AGREES or (b["verdict"] == C.OUTSIDE and "residual" in b["reason"]), b
    used, total = (int(x) for x in p["quantity"].split("over ")[1].split(" bins")[0].split(" of "))
    assert C.MIN_BINS <= used <= total and f"< {C.MIN_BIN_COUNT} counts" in p["quantity"]
    with h5py.File(out) as f:
        d = f["checks/qmodel/qmodel_uniform"]
        assert d["bins_used"][()].sum() == used
        se, P = d["P_richardson_se"][()], d["P_richardson"][()]
    assert (se > 0).all() and np.isfinite(P).all()   # every bin has an error, the empty ones too
    written = _plots(out, tmp_path)
    assert [os.path.basename(w) for w in written] == ["check-qmodel.png"]


def test_unknown_check_is_refused(tmp_path):
    with pytest.raises(RunError, match="unknown check"):
        _run_check(tmp_path, "nonsense", 1.0)
    with pytest.raises(RunError, match="--scale"):
        _run_check(tmp_path, "threeleg", -1.0)


def test_cli_list(tmp_path):
    r = mcwave(["check", "--quick", "--list"], cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "cR_frozen" in r.stdout and "cR_frozen_eps0p9" in r.stdout and "negative" in r.stdout
    r = mcwave(["check", "--only", "bogus"], cwd=str(tmp_path))
    assert r.returncode == 2 and "unknown check" in r.stderr


@pytest.mark.slow
@pytest.mark.mpi
def test_quick_suite_under_mpirun_agrees(tmp_path):
    r = mcwave(["check", "--quick", "--output", str(tmp_path / "check.h5")], cwd=str(tmp_path), np_=2, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    rows = C.read_table(str(tmp_path / "check.h5"))
    assert not [r for r in rows if r["role"] == "check" and r["verdict"] == C.DISAGREES]
    assert sum(r["verdict"] == C.AGREES for r in rows) >= 20


def test_end_to_end_tails(tmp_path):
    """The three-leg tails check: beta extrapolated per p_M and prefactor, measurements
    beside the seed's claims; a larger assumed prefactor lowers beta (the fit trades the
    power law against the stretched exponential); the figure draws."""
    code, out = _run_check(tmp_path, "tails", 1 / 4)
    rows = C.read_table(out)
    assert code == 0 and len(rows) == 2 * 3 and all(r["verdict"] == C.MEASURED for r in rows), rows
    with h5py.File(out) as f:
        d = f["checks/tails"]
        beta, se, pM = d["beta"][()], d["beta_se"][()], d["p_M"][()]
        assert list(d["prefactor"][()]) == [0.0, 1.0, 2.0] and list(pM) == [0.5, 1.0]
    ok = np.isfinite(beta)
    assert ok[1].all(), beta     # p_M = 1 has tail counts enough at 1/4 of the quick statistics
    assert (np.diff(beta[1]) < -3 * np.hypot(se[1, 1:], se[1, :-1])).all(), (beta, se)
    written = _plots(out, tmp_path)
    assert [os.path.basename(w) for w in written] == ["check-tails.png"]


def test_beta_extrapolated_is_refused_without_depths_j_4j_16j(tmp_path):
    from mcwave.observables.histogram import Histogram
    from mcwave.plan import prepare

    plan = prepare(C.make_scene("threeleg_tails.toml", "x", str(tmp_path), {"observables.depths": [100, 400, 1200]}))
    hist = next(o for o in plan.observables if isinstance(o, Histogram))
    assert hist.extrapolation_depths() is None
    b, se, res, note = hist.beta_extrapolated(None, None)
    assert math.isnan(b) and math.isnan(se) and note.startswith("REFUSED: needs depths j, 4j, 16j")


def test_end_to_end_mean_field(tmp_path):
    """The mean-field check: the exact tree <v^2> agrees, the moments' exponent agrees with E3, the
    depth-extrapolated local exponents agree with the deep limit law's,
    the simulated local exponent is refused as not converged (it still falls with v), and the
    lattice and the tree are set side by side in the same window as measurements."""
    code, out = _run_check(tmp_path, "mean_field", 1 / 2)
    rows = {r["quantity"]: r for r in C.read_table(out)}
    (v2,) = [r for q, r in rows.items() if q.startswith("tree <v^2>")]
    (mom,) = [r for q, r in rows.items() if q.startswith("tree limit law")]
    (loc,) = [r for q, r in rows.items() if q.startswith("tree local exponent at")]
    (law,) = [r for q, r in rows.items() if q.startswith("tree local exponent, 1/n-extrapolated")]
    assert v2["verdict"] == C.AGREES and mom["verdict"] == C.AGREES and law["verdict"] == C.AGREES, (v2, mom, law)
    assert loc["verdict"] == C.OUTSIDE and "not converged" in loc["reason"], loc
    assert sum(r["verdict"] == C.MEASURED for r in rows.values()) == 4
    with h5py.File(out) as f:
        d = f["checks/mean_field"]
        assert d["local_tree"].shape == d["local_lattice"].shape == (3, d["v_local"].shape[0])
        assert d["beta_e3"][()] == pytest.approx(math.log(2) / math.log(2 * 0.8), rel=1e-12), d["beta_e3"][()]
    written = _plots(out, tmp_path)
    assert [os.path.basename(w) for w in written] == ["check-mean_field.png"]


def test_end_to_end_pile(tmp_path):
    """The pile check: the BCC wedge's load identity and plastic edge, the passive IFE solution's
    base load by quadrature (all agree), and BCC's distance below both IFE states as a measurement close to
    the closed form's (the grid's kinks move it by at most a few cells' slope)."""
    code, out = _run_check(tmp_path, "pile", 1.0)
    rows = C.read_table(out)
    assert code == 0 and len(rows) == 4
    checks = [r for r in rows if r["role"] == "check"]
    assert len(checks) == 3 and all(r["verdict"] == C.AGREES for r in checks), checks
    (m,) = [r for r in rows if r["role"] == "measurement"]
    assert m["verdict"] == C.MEASURED and m["measured"] == pytest.approx(m["prediction"], abs=2e-3)
    with h5py.File(out) as f:
        d = f["checks/pile"]
        assert d["szz"].shape == d["ife_passive"].shape == d["xi"].shape


def test_end_to_end_pile_point_and_its_figure(tmp_path):
    """The point-force check: every row that counts agrees (the apex rays' extrapolated c_R, E7
    with the force, the homogenised c_R, the flank force's exact split and its c_R), and `mcwave
    plot` draws its figure."""
    code, out = _run_check(tmp_path, "pile_point", 1 / 4)
    rows = C.read_table(out)
    checks = [r for r in rows if r["role"] == "check"]
    assert code == 0 and len(checks) == 6 and all(r["verdict"] == C.AGREES for r in checks), checks
    assert any(p.endswith("-pile_point.png") for p in _plots(out, tmp_path))
