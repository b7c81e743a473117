"""Parameter sweeps ([sweep] in a scene): expansion and validation of every point before any
work, seeds derived per point, the index file, a stop and a resume on 2 ranks giving the
files of an uninterrupted run on 1 rank, and mcwave.load stacking the points."""
import re

import h5py
import numpy as np
import pytest
from conftest import assert_files_identical, mcwave, scene_text

from mcwave import sweep
from mcwave.errors import SceneError
from mcwave.scene import parse_scene

BASE = scene_text('kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.2, ell = 2, tau = "frozen"}',
                  lattice="width = 128\ndepth = 64", load="point = 1.0\npoint_width = 2.0",
                  observables="depths = [32, 64]\nresponse = true",
                  ensemble="realisations = 24576\nblock = 256\nseed = 11", output="out/sw.h5",
                  extra='title = "c_R against eps and ell"')
SWEEP = BASE + '[sweep]\n"model.noise.amplitude" = [0.1, 0.3]\n"model.noise.ell" = [1, 2]\n'


def test_the_product_of_the_lists_each_point_a_scene():
    sw = sweep.job_from_text(SWEEP, "sw.toml")
    assert sw.keys == ("model.noise.amplitude", "model.noise.ell") and len(sw.points) == 4
    assert [(p.model.noise, p.model.ell) for p in sw.points] == [(0.1, 1), (0.1, 2), (0.3, 1), (0.3, 2)]
    assert [p.output for p in sw.points] == [f"out/sw.p00{i}.h5" for i in range(4)] and sw.index == "out/sw.h5"
    assert sw.points[2].source == "sw.toml[point 2: model.noise.amplitude = 0.3, model.noise.ell = 1]"
    # everything else is the base scene's, and the point's text is a scene of its own
    p = sw.points[3]
    assert p.lattice.width == 128 and p.model.tau == 0 and p.title == "c_R against eps and ell"
    assert parse_scene(p.text, "again") == p.replace(source="again")


def test_zip_pairs_the_lists_in_step():
    text = BASE + '[sweep]\nzip = true\n"model.noise.amplitude" = [0.1, 0.3]\n"model.noise.ell" = [1, 2]\n'
    sw = sweep.job_from_text(text, "sw.toml")
    assert [(p.model.noise, p.model.ell) for p in sw.points] == [(0.1, 1), (0.3, 2)]
    with pytest.raises(SceneError, match=r"sweep.zip: with zip = true every list needs the same length"):
        sweep.job_from_text(text.replace("[1, 2]", "[1, 2, 4]"), "sw.toml")


def test_seeds_per_point_common_or_swept():
    seeds = [p.ensemble.seed for p in sweep.job_from_text(SWEEP, "a.toml").points]
    assert len(set(seeds)) == 4 and 11 not in seeds
    # a point's seed is a function of the scene's seed and its own values, not of the other points
    fewer = sweep.job_from_text(SWEEP.replace("[0.1, 0.3]", "[0.3]"), "b.toml").points
    assert [p.ensemble.seed for p in fewer] == seeds[2:]
    other = sweep.job_from_text(SWEEP.replace("seed = 11", "seed = 12"), "a.toml").points
    assert not set(seeds) & {p.ensemble.seed for p in other}
    common = sweep.job_from_text(SWEEP + 'seeds = "common"\n', "a.toml").points
    assert {p.ensemble.seed for p in common} == {11}
    swept = sweep.job_from_text(BASE + '[sweep]\n"ensemble.seed" = [1, 2, 3]\n', "a.toml").points
    assert [p.ensemble.seed for p in swept] == [1, 2, 3]


@pytest.mark.parametrize("body,message", [
    ('"model.noise.amplitude" = []', r'sweep."model.noise.amplitude": expected a non-empty list'),
    ('"model.noise.amplitude" = 0.3', r'sweep."model.noise.amplitude": expected a non-empty list'),
    ('"output.path" = ["a.h5"]', r'\[output\] cannot be swept'),
    ('"sweep.zip" = [true]', r'\[sweep\] cannot be swept'),
    ('amplitude = [0.1]', r"sweep.amplitude: expected a dotted key"),
    ('seeds = "shared"\n"model.courant" = [0.5]', r"sweep.seeds: 'shared' is not one of"),
    ('zip = true', r"sweep: nothing to sweep"),
    ('"model.courant" = [0.5, 0.99]',                     # the point, not the scene, is named
     r"sw.toml\[point 1: model.courant = 0.99\]: model.courant: CFL violated"),
    ('"model.nosuch" = [1]', r"sw.toml\[point 0: model.nosuch = 1\]: model.nosuch: unknown key"),
])
def test_every_point_is_validated(body, message):
    with pytest.raises(SceneError, match=message):
        sweep.job_from_text(BASE + "[sweep]\n" + body + "\n", "sw.toml")


def test_the_plan_of_every_point_is_checked_before_any_work(tmp_path):
    """The physics checks (plan.prepare) of the last point refuse the whole sweep: one line,
    exit 2, nothing written."""
    (tmp_path / "sw.toml").write_text(BASE + '[sweep]\n"model.noise.ell" = [1, 2, 3]\n')
    r = mcwave(["run", "sw.toml"], cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and not (tmp_path / "out").exists()
    assert re.search(r"sw.toml\[point 2: model.noise.ell = 3\]: lattice.width: 128 must be a multiple of "
                     r"model.noise.ell", r.stderr), r.stderr


def test_a_sweep_is_not_one_scene():
    with pytest.raises(SceneError, match=r"\[sweep\]: this is a sweep, a queue of scenes"):
        parse_scene(SWEEP, "sw.toml")


def index_columns(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in ("status", "file", "seed", "model_noise_amplitude", "model_noise_ell")}


@pytest.mark.mpi
def test_stop_resume_and_load_on_two_ranks(tmp_path):
    """Stopped by --max-time part-way, resumed: every point file equals an uninterrupted
    1-rank run's, the index says complete, and mcwave.load stacks the points along `point`,
    from which c_R against (eps, ell) is one line."""
    import mcwave as api

    ref, d = tmp_path / "ref", tmp_path / "run"
    for x in (ref, d):
        x.mkdir()
        (x / "sw.toml").write_text(SWEEP)
    assert mcwave(["run", "--quiet", "sw.toml"], cwd=ref).returncode == 0
    r = mcwave(["run", "--quiet", "--max-time", "0.02", "sw.toml"], cwd=d, np_=2)   # part-way on any machine
    assert r.returncode == 3, r.stderr
    cols = index_columns(d / "out" / "sw.h5")
    assert b"complete" not in set(cols["status"][-1:]) and len(cols["status"]) == 4
    r = mcwave(["run", "--quiet", "--resume", "sw.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    for i in range(4):
        assert_files_identical(ref / "out" / f"sw.p00{i}.h5", d / "out" / f"sw.p00{i}.h5")
    cols = index_columns(d / "out" / "sw.h5")
    assert [s.decode() for s in cols["status"]] == ["complete"] * 4
    assert list(cols["model_noise_amplitude"]) == [0.1, 0.1, 0.3, 0.3] and list(cols["model_noise_ell"]) == [1, 2] * 2
    show = mcwave(["show", "out/sw.h5"], cwd=d)
    assert show.returncode == 0 and "4 points (product of model.noise.amplitude, model.noise.ell)" in show.stdout

    tree = api.load(d / "out" / "sw.h5")
    mean = tree["response"]["G"]
    assert mean.dims[0] == "point" and "depth" in mean.dims and mean.sizes["point"] == 4
    c_R = tree["response"]["c_R"].set_index(point=["model_noise_amplitude", "model_noise_ell"]).unstack("point")
    assert c_R.dims == ("model_noise_amplitude", "model_noise_ell")
    for i, (eps, ell) in enumerate([(0.1, 1), (0.1, 2), (0.3, 1), (0.3, 2)]):
        with h5py.File(d / "out" / f"sw.p00{i}.h5", "r") as f:
            stored = float(np.squeeze(f["response/c_R"][()]))
        assert float(c_R.sel(model_noise_amplitude=eps, model_noise_ell=ell)) == stored
