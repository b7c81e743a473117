"""mcwave mlmc: the multilevel c_R agrees with a plain run on its finest grid, the level
differences vanish where the scheme is exact, the allocation and the file are the same on
any rank count and after a resume, and bad input is refused before any file is written."""
import math
import os

import h5py
import numpy as np
import pytest
from conftest import assert_files_identical, mcwave, run_in_process, scene_text

from mcwave import mlmc
from mcwave.cost import refined_text
from mcwave.scene import parse_scene

# block noise: c_R has a grid error here (frozen noise barely has one), so the levels matter
WAVE = scene_text('kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.5, ell = 2, tau = 2}',
                  lattice="width = 128\ndepth = 40", load="point = 1.0\npoint_width = 2.0",
                  observables="depths = [20, 40]\nresponse = true",
                  ensemble="realisations = 512\nblock = 16\nseed = 7", output="w.h5")
ARGS = ["--target", "response.c_R=2e-3", "--pilot", "128", "--max-level", "2"]
# timing-dependent entries: the measured core-seconds (the allocation does not use them)
TIMED = ("multilevel/C", "timing")


@pytest.fixture(scope="module")
def one_rank(tmp_path_factory):
    d = tmp_path_factory.mktemp("mlmc1")
    (d / "w.toml").write_text(WAVE)
    r = mcwave(["mlmc", "w.toml", "--output", "m.h5"] + ARGS, cwd=d, timeout=300)
    assert r.returncode == 0, r.stderr
    return d


def test_multilevel_agrees_with_a_plain_run_on_the_finest_grid(one_rank, tmp_path, monkeypatch):
    with h5py.File(one_rank / "m.h5") as f:
        g = f["multilevel"]
        c, se, L = g.attrs["c_R"], g.attrs["c_R_stderr"], int(g.attrs["levels"])
        assert math.isfinite(c) and se > 0 and L >= 1
        assert list(g["grid"][()]) == [2**k for k in range(len(g["N"]))]
        assert list(g["in_estimate"][()]) == [k <= L for k in range(len(g["N"]))]
        assert g.attrs["saving"] > 0 and g.attrs["cost"] > 0
        assert 1 <= g.attrs["grid_required"] <= 2**L and g.attrs["cost_grid_required"] > 0
        assert (g["N"][()] >= 128).all()
    monkeypatch.chdir(tmp_path)
    s = parse_scene(WAVE, source="w.toml")
    plain = parse_scene(refined_text(s, 2**L, 2048, "plain.h5", seed=99))
    _, _, sections = run_in_process(plain)
    q = next(x for x in sections if x.name == "response").quantities["c_R"]
    assert abs(c - float(q.data)) < 4.0 * math.hypot(se, float(q.stderr)), (c, se, q.data, q.stderr)


def test_show_reads_the_file(one_rank, capsys):
    from mcwave import cli

    assert cli.main(["show", str(one_rank / "m.h5")]) == 0
    out = capsys.readouterr().out
    assert "mcwave multilevel file" in out and "multilevel c_R of w.toml" in out and "/multilevel/N " in out


def test_level_differences_vanish_where_the_scheme_is_exact(tmp_path):
    """No noise at Courant 1: the leapfrog is exact, c_R^2 = c0^2 on every grid."""
    exact = WAVE.replace("courant = 0.5", "courant = 1.0").replace(
        "noise = {amplitude = 0.5, ell = 2, tau = 2}", "c0 = 1.0")
    (tmp_path / "w.toml").write_text(exact)
    r = mcwave(["mlmc", "w.toml", "--output", "m.h5", "--target", "response.c_R=1e-3", "--pilot", "64",
                "--max-level", "2"], cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "m.h5") as f:
        g = f["multilevel"]
        assert np.abs(g["mean"][1:]).max() < 1e-12
        assert abs(g["mean"][0] - 1.0) < 1e-12 and abs(g.attrs["c_R"] - 1.0) < 1e-12


@pytest.mark.mpi
def test_same_file_on_two_ranks(one_rank, tmp_path):
    (tmp_path / "w.toml").write_text(WAVE)
    r = mcwave(["mlmc", "w.toml", "--output", "m.h5"] + ARGS, cwd=tmp_path, np_=2, timeout=300)
    assert r.returncode == 0, r.stderr
    assert_files_identical(one_rank / "m.h5", tmp_path / "m.h5", skip=TIMED)
    with h5py.File(one_rank / "m.h5") as a, h5py.File(tmp_path / "m.h5") as b:
        for k in ("levels", "c_R", "c_R_stderr", "bias"):
            assert a["multilevel"].attrs[k] == b["multilevel"].attrs[k], k
        files = list(a["multilevel/files"].asstr()[()])
    for name in files:
        assert_files_identical(one_rank / "m" / name, tmp_path / "m" / name, skip=TIMED)


def test_resume_after_a_stop_gives_the_same_file(one_rank, tmp_path):
    """Stopped part-way through the first level's pilot (a SIGTERM at its block 3: the same
    clean stop as --max-time, but at a fixed point, not after a wall time this machine may
    beat), exit 3 and no multilevel file; --resume then gives the uninterrupted file."""
    (tmp_path / "w.toml").write_text(WAVE)
    env = dict(os.environ, MCWAVE_INJECT_FAULT="signal:3")
    stopped = mcwave(["mlmc", "w.toml", "--output", "m.h5"] + ARGS, cwd=tmp_path, timeout=300, env=env)
    assert stopped.returncode == 3 and "--resume" in stopped.stderr, stopped.stderr
    assert not (tmp_path / "m.h5").exists() and (tmp_path / "m").is_dir()
    resumed = mcwave(["mlmc", "w.toml", "--output", "m.h5", "--resume"] + ARGS, cwd=tmp_path, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert_files_identical(one_rank / "m.h5", tmp_path / "m.h5", skip=TIMED)


def test_max_time_stops_cleanly(tmp_path):
    (tmp_path / "w.toml").write_text(WAVE)
    stopped = mcwave(["mlmc", "w.toml", "--output", "m.h5", "--max-time", "0.001"] + ARGS, cwd=tmp_path, timeout=300)
    assert stopped.returncode == 3 and "--max-time used up" in stopped.stderr, stopped.stderr
    assert not (tmp_path / "m.h5").exists()


def test_allocation_minimises_work_at_the_variance():
    V, W, eps2 = [4.0, 1e-2, 1e-3], [1.0, 5.0, 20.0], 1e-4
    N = mlmc.allocate(V, W, eps2)
    assert np.sum(np.asarray(V) / N) <= eps2 / 2 * (1 + 1e-12)
    # Lagrange: N_l W_l / sqrt(V_l W_l) is the same on every level (up to the rounding up)
    V, W = np.asarray(V), np.asarray(W)
    ratio = N * W / np.sqrt(V * W)
    step = W / np.sqrt(V * W)                 # what rounding one realisation up moves it by
    assert (ratio - ratio.min() <= step).all()
    # and so the work is the continuous optimum (2 / eps2) (sum sqrt(V W))^2, up to that rounding
    best = 2.0 / eps2 * np.sum(np.sqrt(V * W)) ** 2
    assert best <= np.sum(N * W) <= best + W.sum()


def test_bias_estimate():
    b, alpha, measured, _ = mlmc.bias_estimate([1.0, 4e-3, 1e-3], [1e-3, 1e-5, 1e-5], 2)
    assert measured and alpha == pytest.approx(2.0) and b == pytest.approx(1e-3 / 3)
    b, alpha, measured, note = mlmc.bias_estimate([1.0, 4e-3, 1e-6], [1e-3, 1e-5, 1e-5], 2)
    assert not measured and alpha == 2.0 and b == pytest.approx((1e-6 + 2e-5) / 3) and "bound" in note


@pytest.mark.parametrize("scene, args, expect", [
    ("threeleg", ["--target", "response.c_R=1e-3"], "model.kind"),
    ("wave", ["--target", "response.peak_speed=1e-3"], "--target"),
    ("wave", ["--target", "response.c_R"], "--target"),
    ("wave", ["--target", "response.c_R=1e-3", "--pilot", "8"], "--pilot"),
    ("wave", ["--target", "response.c_R=1e-3", "--max-level", "0"], "--max-level"),
    ("wave", ["--target", "response.c_R=1e-3", "--max-level", "1"], "--max-level: must be between 2 and 8"),
    # frozen cells of 2 sites at courant 0.5: a 16-layer transient, and only n = 40 past it
    ("frozen", ["--target", "response.c_R=1e-3"], "c_R: the medium's transient lasts 16 layers"),
])
def test_bad_input_is_one_line_before_any_file(scene, args, expect, tmp_path, monkeypatch, capsys):
    from mcwave import cli

    text = WAVE if scene == "wave" else scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                                                   observables="response = true", output="t.h5")
    if scene == "frozen":
        text = WAVE.replace("tau = 2", 'tau = "frozen"').replace("depths = [20, 40]", "depths = [10, 40]")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(text)
    rc = cli.main(["mlmc", "s.toml", "--output", "m.h5"] + args)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("mcwave: error: ") and expect in err, err
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


def test_unreachable_accuracy_is_refused_with_nan_and_a_note(tmp_path):
    """A target the bias criterion cannot meet by --max-level: c_R and its error are NaN in the
    file and the note says why (no number that could be confidently wrong)."""
    (tmp_path / "w.toml").write_text(WAVE)
    args = ["--target", "response.c_R=1e-9", "--pilot", "64", "--max-level", "2"]
    r = mcwave(["mlmc", "w.toml", "--output", "m.h5"] + args, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "m.h5") as f:
        a = f["multilevel"].attrs
        assert math.isnan(a["c_R"]) and math.isnan(a["c_R_stderr"])
        assert a["c_R_note"].startswith("REFUSED: the bias criterion"), a["c_R_note"]


def test_stat_error_covers_the_scatter_over_seeds(tmp_path, monkeypatch, capsys):
    """64 seeds of the multilevel run. For the seeds that chose the same levels L (the same
    estimator) the scatter of c_R is its quoted c_R_stderr (coverage.summarise's ratio in
    the coverage test's range). Over all seeds, choice of L included, the quoted rms error
    (stderr and grid bias) covers the distance to the finest grid's c_R, pooled over every
    seed's pilots on all three grids: rms of (c_R - that) / rmse below the range's top."""
    from mcwave import cli
    from mcwave.check import coverage

    monkeypatch.chdir(tmp_path)
    rows, means = [], []
    for k in range(64):
        (tmp_path / f"w{k}.toml").write_text(WAVE.replace("seed = 7", f"seed = {1000 + k}"))
        assert cli.main(["mlmc", f"w{k}.toml", "--output", f"m{k}.h5"] + ARGS) == 0
        with h5py.File(tmp_path / f"m{k}.h5") as f:
            a = f["multilevel"].attrs
            rows.append((int(a["levels"]), a["c_R"], a["c_R_stderr"], a["rmse"]))
            means.append(f["multilevel/mean"][:3])        # the pilots reach grid x4 in every seed
    capsys.readouterr()
    L, c, se, rmse = np.array(rows).T
    for level in (1, 2):
        pick = L == level
        assert pick.sum() >= 16, np.bincount(L.astype(int))          # both estimators seen, often
        r = coverage.summarise(c[pick], se[pick])
        assert coverage.RATIO_RANGE[0] <= r["ratio"] <= coverage.RATIO_RANGE[1], (level, r)
    finest = math.sqrt(np.mean(means, axis=0).sum())        # c_R on grid x4, all seeds' pilots
    z = (c - finest) / rmse
    assert 0.5 < math.sqrt(np.mean(z * z)) < coverage.RATIO_RANGE[1], z
