"""mcwave cost: refined grids see the same medium, errors fall like N^-1/2, Richardson's
rule, the table, and the plot script."""
import argparse
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import scene_text

from mcwave import cost, reference, rng
from mcwave.scene import parse_scene

WAVE = scene_text('kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.3, ell = 4, tau = 3}',
                  lattice="width = 480\ndepth = 120", load="point = 1.0\npoint_width = 3.0",
                  observables="depths = [60, 120]\nresponse = true",
                  ensemble="realisations = 2048\nblock = 64\nseed = 5", output="w.h5")


def test_refined_scene_keeps_the_physics():
    s = parse_scene(WAVE, source="w.toml")
    r = parse_scene(cost.refined_text(s, 2, 64, "r.h5"))
    assert (r.lattice.width, r.lattice.depth) == (960, 240)
    assert (r.model.ell, r.model.tau, r.model.dx) == (8, 6, 0.5)
    assert r.load.point_width == 6.0 and r.observables.depths == (120, 240)
    assert r.ensemble.realisations == 64 and r.ensemble.seed == 5 and r.output == "r.h5"
    # same physical speed and depth: dz halves with dx
    from mcwave.models import model_for
    m1, m2 = model_for(s), model_for(r)
    assert m2.dz == m1.dz / 2 and m2.c0 == m1.c0
    assert r.lattice.depth * m2.dz == s.lattice.depth * m1.dz


def test_refined_grid_sees_the_same_medium():
    """On the scene refined 2x by `refined_text`, the noise 1 + v at every physical point
    (site 2i and 2i+1, layers 2n and 2n+1) is the coarse grid's at (i, n), as the numpy twin
    of the kernel's draw_noise (mcwave.reference.wave) draws it from each scene's own ell and
    tau (noise layer n // tau at layer n)."""
    s = parse_scene(WAVE, source="w.toml")
    r = parse_scene(cost.refined_text(s, 2, 4, "r.h5"))
    key = rng.stream_key(s.ensemble.seed, rng.STREAM_MEDIUM)

    def noise(scene, n_layers):
        w, L = scene.model, scene.lattice.width
        A = np.empty((L // w.ell, 3))
        onev = []
        for n in range(n_layers + 1):
            reference.wave.draw_noise(A, key, n // w.tau if w.tau > 0 else 0, 100, w.noise)
            onev.append(np.repeat(A, w.ell, axis=0))
        return np.stack(onev)                                # (layers, sites, realisations)

    coarse, fine = noise(s, 20), noise(r, 41)
    for dn in (0, 1):
        for di in (0, 1):
            assert np.array_equal(fine[dn:40:2, di::2], coarse[:20])
    assert not np.array_equal(coarse[0], coarse[s.model.tau])   # redrawn after tau layers: a real test


def test_richardson_on_a_known_law():
    h = np.array([1.0, 0.5, 0.25])
    q = 2.0 + 0.3 * h**2
    diffs = [q[0] - q[1], q[1] - q[2]]
    p, q_inf, errors, measured = cost.richardson(list(q), diffs, [1e-9, 1e-9])
    assert measured and p == pytest.approx(2.0) and q_inf == pytest.approx(2.0)
    assert errors[0] == pytest.approx(0.3)
    assert cost.richardson(list(q), diffs, [1.0, 1.0]) is None          # not resolved
    p2, q2, _, measured2 = cost.richardson(list(q[:2]), diffs[:1], [1e-9])
    assert not measured2 and p2 == cost.SCHEME_ORDER and q2 == pytest.approx(2.0)


def test_fit_rate():
    n = np.array([64, 128, 256, 512, 1024.0])
    r, e = cost.fit_rate(n, 3.0 / np.sqrt(n))
    assert r == pytest.approx(-0.5) and e < 1e-3


def test_cost_end_to_end(tmp_path, monkeypatch, capsys):
    """Error falls like N^-1/2 (measured as the scatter of independent estimates), the
    paired grids measure their difference better than independent runs could, the file
    plots, and --progress says which run (statistics, each grid) it is in."""
    from mpi4py import MPI

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MCWAVE_PROGRESS_EVERY", "0.01")
    (tmp_path / "w.toml").write_text(WAVE)
    p = argparse.ArgumentParser()
    cost.configure(p)
    args = p.parse_args(["w.toml", "--output", "c.h5", "--progress"])
    assert cost.main(args, MPI.COMM_WORLD) == 0
    err = capsys.readouterr().err
    assert "cost statistics (1/4)" in err and "cost grid x4 (4/4)" in err and "\r" not in err, err
    with h5py.File("c.h5") as f:
        names = list(f["statistical/quantity"].asstr()[()])
        i = names.index("response.c_R")
        rate, rate_err = f["statistical/rate"][i], f["statistical/rate_stderr"][i]
        assert abs(rate + 0.5) < 3 * rate_err
        q = f["discretisation/response.c_R"]
        # the grids share the medium, so their difference is more precise than independent runs
        assert q["diff_stderr"][0] < 0.9 * np.hypot(q["stderr"][0], q["stderr"][1])
        assert f["table/quantity"].shape[0] > 0
    r = subprocess.run([os.path.join(os.path.dirname(sys.executable), "mcwave"), "plot", "c.h5", "-o",
                        str(tmp_path / "png")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "png" / "c-statistical.png").exists() and (tmp_path / "png" / "c-grid.png").exists()
