"""Stochastic wave equation: E7, E8, E9, E10 (the kernel against its numpy twin: test_twins.py)."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import reference, rng
from mcwave.models import wave
from mcwave.scene import parse_scene


def kernel(top, n, r, eps, ell=1, tau=1, gravity=0.0, seed=6, rid0=0, segments=(0,)):
    """The numba kernel from s[0] = top (zero shear) to layer n, in segments."""
    L, B = top.shape
    P = top[None].copy()
    S = np.zeros((1, L, B))
    key = rng.stream_key(seed, rng.STREAM_MEDIUM)
    A, U, N = np.ones((L // ell, B)), np.empty((3, B)), np.empty((2, B))
    bounds = list(segments) + [n]
    for a, b in zip(bounds[:-1], bounds[1:]):
        wave.advance((P, S, A, U, N), np.array([gravity]), wave.Medium(key, r * r, eps, ell, tau), rid0, a, b)
    return P[0], key


def twin_history(top, key, n_to, r, eps, ell, tau):
    """s[n] for n = 0 .. n_to and 1 + v[n] on every site for n < n_to, from the numpy twin
    advanced one layer at a time from s[0] = top (zero shear, no gravity)."""
    L, B = top.shape
    P, S = top[None].copy(), np.zeros((1, L, B))
    A, U, N = np.ones((L // ell, B)), np.empty((3, B)), np.empty((2, B))
    s, onev = [top.copy()], []
    for n in range(n_to):
        reference.wave.advance((P, S, A, U, N), np.zeros(1), wave.Medium(key, r * r, eps, ell, tau), 0, n, n + 1)
        s.append(P[0].copy())
        onev.append(np.repeat(A, ell, axis=0))
    return s, onev


@pytest.mark.parametrize("eps,ell,tau", [(0.0, 1, 1), (0.4, 1, 1), (0.3, 3, 5), (0.5, 2, 0)])
def test_staggered_kernel_equals_the_three_level_leapfrog(eps, ell, tau):
    """The kernel's staggered (P, S) form against the textbook three-level leapfrog, an
    independent formulation (S eliminated), to round-off, in segments, with gravity."""
    L, B, n, r = 48, 5, 41, 0.6
    top = np.random.default_rng(3).random((L, B))
    s, key = kernel(top, n, r, eps, ell, tau, gravity=0.3, rid0=9, segments=(0, 7, 30))
    ref = reference.wave.three_level(top, 0.3, key, 9, n, r, eps, ell, tau)
    np.testing.assert_allclose(s, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("tau", [1, 3, 0])
def test_E7_conservation(tau):
    L, B = 120, 8
    top = np.random.default_rng(4).exponential(size=(L, B))
    for n in (1, 2, 97):
        s, _ = kernel(top, n, 0.5, 0.6, ell=4, tau=tau, gravity=0.25)
        np.testing.assert_allclose(s.sum(axis=0), top.sum(axis=0) + n * 0.25 * L, rtol=1e-12)


def test_E8_exact_rays_at_courant_one():
    L, n = 200, 77
    top = np.zeros((L, 1))
    top[L // 2] = 3.0
    s, _ = kernel(top, n, 1.0, 0.0)
    expect = np.zeros(L)
    expect[L // 2 - n] = expect[L // 2 + n] = 1.5
    np.testing.assert_allclose(s[:, 0], expect, atol=1e-13)


def test_E10_leapfrog_identity_per_realisation():
    """M2[n+1] - 2 M2[n] + M2[n-1] = 2 r^2 (F + sum_i v[n,i] s[n,i]), i from the load."""
    L, B, r, F = 160, 6, 0.7, 2.0
    top = np.zeros((L, B))
    top[L // 2] = F
    key = rng.stream_key(6, 0)
    hist, onevs = twin_history(top, key, 60, r, 0.5, 2, 3)
    i2 = ((np.arange(L) - L // 2) ** 2)[:, None]
    M2 = np.array([(i2 * s).sum(axis=0) for s in hist])
    for n in range(1, 60):
        s, onev = hist[n], onevs[n]
        rhs = 2 * r * r * (F + ((onev - 1.0) * s).sum(axis=0))
        np.testing.assert_allclose(M2[n + 1] - 2 * M2[n] + M2[n - 1], rhs, rtol=1e-10, atol=1e-9)


def wave_scene(tmp_path, noise, name, realisations=2048, depths=(30, 60, 90)):
    return parse_scene(scene_text(
        f'kind = "wave"\ncourant = 0.5\nnoise = {noise}',
        lattice="width = 256\ndepth = 90", load="point = 1.0\npoint_width = 2.0",
        observables=f"depths = {list(depths)}\nresponse = true\nnegative = true",
        ensemble=f"realisations = {realisations}\nblock = 64\nseed = 12",
        output=str(tmp_path / f"{name}.h5")))


def test_E9_white_noise_mean_obeys_noiseless_scheme(tmp_path):
    """Noise redrawn every layer is independent of the state it multiplies: <s> is the
    noiseless scheme, exactly in expectation (and c_R = c0)."""
    noisy = run_in_process(wave_scene(tmp_path, "{amplitude = 0.5, ell = 1, tau = 1}", "white"))[2]
    clean = run_in_process(wave_scene(tmp_path, "{amplitude = 0.0}", "clean", realisations=64))[2]
    G, err = noisy[0].quantities["G"].data, noisy[0].quantities["G"].stderr
    G0 = clean[0].quantities["G"].data
    assert np.all(clean[0].quantities["G"].stderr == 0)        # no noise, no spread
    ok = err > 1e-9
    z = (G[ok] - G0[ok]) / err[ok]
    assert np.abs(z).max() < 5 and 0.7 < (z**2).mean() < 1.3
    c, cerr = noisy[0].quantities["c_R"].data[()], noisy[0].quantities["c_R"].stderr[()]
    c0 = clean[0].quantities["c_R"].data[()]
    assert abs(c - c0) < 4 * cerr


def test_negative_stress_needs_noise(tmp_path):
    """At Courant number 1 without noise the response is two positive rays: no negative
    stress; with frozen noise, much of the light cone is negative (docs/physics.md section 6.6)."""
    s = parse_scene(scene_text('kind = "wave"\ncourant = 1.0', lattice="width = 256\ndepth = 90",
                               observables="depths = [90]\nnegative = true",
                               ensemble="realisations = 16\nblock = 16", output=str(tmp_path / "a.h5")))
    q = run_in_process(s)[2][0].quantities
    assert q["point_stress"].data[0] == 0.0
    q = run_in_process(wave_scene(tmp_path, "{amplitude = 0.5, ell = 2, tau = \"frozen\"}", "fz", 128))[2][1].quantities
    assert q["point_stress"].data[-1] > 0.2
