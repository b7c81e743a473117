"""Hard cases stay numerically stable (docs/physics.md section 8): strong frozen noise,
Courant number 1, 10^4 layers, p_M = 1, q_M = 1, parametric growth under white noise,
conservation to round-off in all of them, and non-finite values caught by name."""
import numpy as np
import pytest
from conftest import mcwave, run_in_process, scene_text
from test_wave import kernel as wave_kernel

from mcwave import theory
from mcwave.scene import parse_scene


def run(tmp_path, name, model, lattice, load, observables, ensemble):
    s = parse_scene(scene_text(model, lattice=lattice, load=load, observables=observables,
                               ensemble=ensemble, output=str(tmp_path / f"{name}.h5")))
    _, result, sections = run_in_process(s)
    return {sec.name: sec for sec in sections}


def conservation(sections):
    return float(np.max(sections["diagnostics"].quantities["conservation"].data))


def test_strong_frozen_noise_gives_homogenised_speed(tmp_path):
    """eps = 0.9: second order (c_R/c0 = 0.854) fails; exact long-wavelength homogenisation
    c_R/c0 = <(1+v)^-1>^-1/2 = 0.7819 holds for a pulse (8 sites) much wider than the
    noise cells (1 site). Measured against the same scheme without noise."""
    common = dict(lattice="width = 1024\ndepth = 400", load="point = 1.0\npoint_width = 8.0",
                  observables="depths = [100, 200, 300, 400]\nresponse = true")
    noisy = run(tmp_path, "strong", 'kind = "wave"\ncourant = 0.7\nnoise = {amplitude = 0.9, ell = 1, tau = "frozen"}',
                ensemble="realisations = 2048\nblock = 64\nseed = 1", **common)
    clean = run(tmp_path, "clean", 'kind = "wave"\ncourant = 0.7', ensemble="realisations = 8\nblock = 8", **common)
    c, err = noisy["response"].quantities["c_R"].data[()], noisy["response"].quantities["c_R"].stderr[()]
    ratio, ratio_err = (c / clean["response"].quantities["c_R"].data[()],
                        err / clean["response"].quantities["c_R"].data[()])
    assert abs(ratio - theory.cR_homogenised(0.9)) < 4 * ratio_err
    assert abs(ratio - theory.cR_frozen(theory.vbar2_uniform(0.9))) > 20 * ratio_err
    assert conservation(noisy) < 1e-12


def test_courant_one_is_exact_over_ten_thousand_layers():
    L, n = 20100, 10_000
    top = np.zeros((L, 1))
    top[L // 2] = 1.0
    s = wave_kernel(top, n, 1.0, 0.0)[0][:, 0]
    expect = np.zeros(L)
    expect[L // 2 - n] = expect[L // 2 + n] = 0.5
    assert np.array_equal(s, expect)


def test_cfl_limit_with_frozen_noise_stays_bounded():
    """r^2 (1 + eps) = 1 exactly: frozen noise conserves the scheme's energy, so the field
    stays bounded over 4000 layers and the load is conserved."""
    eps = 0.5
    r = 1.0 / np.sqrt(1.0 + eps)
    L, B, n = 512, 8, 4000
    top = np.random.default_rng(0).random((L, B))
    total = top.sum(axis=0)
    s = wave_kernel(top, n, r, eps, ell=2, tau=0, seed=3)[0]
    assert np.isfinite(s).all() and np.abs(s).max() < 10.0
    np.testing.assert_allclose(s.sum(axis=0), total, rtol=1e-12)


@pytest.mark.parametrize("name,model,width,load,obs", [
    ("threeleg_pM1", 'kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}', 15000,
     "point = 1.0\ngravity = 1.0", "response = true\nnegative = true\nhistogram = true"),
    ("qmodel_qM1", 'kind = "qmodel"\nq = {dist = "uniform", lo = 0.0, hi = 1.0}', 1024,
     "point = 1.0\ngravity = 1.0", "response = true\nhistogram = {range = [0.0, 10.0]}"),
    ("wave_frozen", 'kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.5, ell = 2, tau = "frozen"}', 10500,
     "point = 1.0\npoint_width = 2.0", "response = true\nnegative = true"),
])
def test_ten_thousand_layers(tmp_path, name, model, width, load, obs):
    sec = run(tmp_path, name, model, f"width = {width}\ndepth = 10000", load,
              f"depths = [1000, 10000]\n{obs}", "realisations = 4\nblock = 2\nseed = 3")
    assert conservation(sec) < 1e-12
    G = sec["response"].quantities["G"].data
    assert np.isfinite(G).all()
    np.testing.assert_allclose(G.sum(axis=1), 1.0, rtol=1e-12)
    if "histogram" in sec:
        assert np.isfinite(sec["histogram"].quantities["P"].data).all()


def test_q_equal_one_is_a_pure_shift(tmp_path):
    """q+ = 1 everywhere: every grain sends all its weight down-right, exactly."""
    sec = run(tmp_path, "shift", 'kind = "qmodel"\nq = {dist = "fixed", value = 1.0}', "width = 256\ndepth = 100",
              "point = 1.0", "depths = [37, 100]\nresponse = true", "realisations = 2\nblock = 2")
    G = sec["response"].quantities["G"].data
    assert G[0, 128 + 37] == 1.0 and G[1, 128 + 100] == 1.0 and G.sum() == 2.0


def test_white_noise_growth_is_measured_and_flagged(tmp_path):
    """Strong white-in-time noise over many layers: the ensemble variance grows like
    exp(~0.1 eps^2 n) (docs/physics.md section 8.3). The run finishes without overflow, stores the
    growth rate, and flags the mean as buried in noise at the bottom, not above."""
    eps = 0.8
    sec = run(tmp_path, "white", f'kind = "wave"\ncourant = 0.5\nnoise = {{amplitude = {eps}, ell = 1, tau = 1}}',
              "width = 2600\ndepth = 1200", "point = 1.0\npoint_width = 4.0",
              "depths = [20, 300, 600, 900, 1200]\nresponse = true", "realisations = 512\nblock = 32\nseed = 2")
    q = sec["response"].quantities
    assert np.isfinite(q["G"].data).all() and np.isfinite(q["spread"].data).all()
    rate = q["variance_growth_rate"].data[()]
    assert 0.75 * 0.1 * eps**2 < rate < 1.25 * 0.1 * eps**2      # "roughly exp(0.1 eps^2 n)"
    assert q["snr"].data[0] > 5 and q["snr"].data[-1] < 3
    assert sec["response"].attrs["mean_buried_in_noise"] is True
    assert any("BURIED" in r.note for r in sec["response"].rows)
    assert conservation(sec) < 1e-12


def test_non_finite_values_stop_the_run_naming_realisation_and_layer(tmp_path):
    (tmp_path / "s.toml").write_text(scene_text(
        'kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}', lattice="width = 128\ndepth = 40",
        load="point = 1.0\ngravity = 1e308", observables="depths = [20, 40]\nresponse = true\nnegative = true",
        ensemble="realisations = 16\nblock = 8", output="out.h5"))
    r = mcwave(["run", "s.toml"], cwd=tmp_path, np_=2)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
    assert "non-finite stress in realisation 0" in r.stderr and "first at layer 2" in r.stderr
    assert not (tmp_path / "out.h5").exists()
