"""The result file describes itself: units and descriptions on every dataset, errors
and sample counts beside estimates, provenance and timings; block tallies read back."""
import h5py
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave.scene import parse_scene
from mcwave.stats import merge_all
from mcwave.store import is_dimension, open_result, read_groups


def test_layout_and_provenance(tmp_path):
    s = parse_scene(scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                               load="point = 1.0\ngravity = 1.0",
                               observables="depths = [20, 40]\nresponse = true\nnegative = true\nhistogram = true",
                               ensemble="realisations = 64\nblock = 16\nseed = 3",
                               output=str(tmp_path / "r.h5")))
    _, result, _ = run_in_process(s)
    with open_result(s.output) as f:
        for k in ("mcwave_version", "numpy_version", "numba_version", "mpi4py_version", "h5py_version",
                  "n_ranks", "seed", "status"):
            assert k in f.attrs, k
        assert f["scene"][()].decode() == s.text
        t = f["timing"].attrs
        assert 0 < t["compile_s"] < t["wall_s"] and 0 < t["run_s"] < t["wall_s"]
        assert t["site_updates"] == 64 * 2 * 128 * 40        # realisations x channels x width x layers
        np.testing.assert_allclose(t["site_updates_per_s"], t["site_updates"] / t["run_s"])
        for group in ("response", "negative", "histogram"):
            for name, ds in f[group].items():
                if is_dimension(ds):            # a dimension without values (slot, edge, window)
                    continue
                assert isinstance(ds.attrs["units"], str) and ds.attrs["units"], (group, name)
                assert isinstance(ds.attrs["description"], str) and ds.attrs["description"], (group, name)
                if not name.endswith("_stderr") and f"{name}_stderr" in f[group]:
                    # the baseline without disorder is one deterministic realisation
                    assert ds.attrs["n_samples"] == (1 if name.endswith("_clean") else 64), name
        assert f["summary/label"].shape[0] > 0
        groups = read_groups(f, s.ensemble)
    assert groups.counts.tolist() == result.state.counts.tolist() == [1, 1, 1, 1]
    a, b = merge_all(result.ordered()), merge_all(groups.ordered())
    assert np.array_equal(a["response"]["G@1"].mean, b["response"]["G@1"].mean)
    assert np.array_equal(a["histogram"]["counts@1"].counts, b["histogram"]["counts@1"].counts)
    with h5py.File(s.output) as f:
        G = f["response/G"][()]
    np.testing.assert_allclose(G.sum(axis=1), 1.0, rtol=1e-12)   # E7 on the mean


def test_model_parameters_are_root_attributes(tmp_path):
    """A file can be read without parsing its scene text: the noise, the disorder, the
    geometry as simulated."""
    s = parse_scene(scene_text('kind = "wave"\ncourant = 0.4\ndx = 2.0\nc0 = 3.0\n'
                               'noise = {amplitude = 0.2, ell = 4, tau = "frozen"}',
                               lattice="width = 256\ndepth = 40", load="point = 1.0\npoint_width = 3.0",
                               ensemble="realisations = 4\nblock = 2", output=str(tmp_path / "w.h5")))
    run_in_process(s)
    with open_result(s.output) as f:
        a = f.attrs
        assert a["model_kind"] == "wave" and a["model_noise_amplitude"] == 0.2 and a["model_noise_ell"] == 4
        assert a["model_noise_tau"] == "frozen" and a["model_courant"] == 0.4
        assert a["model_dx"] == 2.0 and a["model_c0"] == 3.0 and a["model_dz"] == 0.4 * 2.0 / 3.0
        assert a["lattice_width"] == 256 and a["load_point_width"] == 3.0 and a["load_overload"] == "none"
    s = parse_scene(scene_text('kind = "qmodel"\nq = {dist = "uniform", lo = 0.1, hi = 0.9}', load="gravity = 1.0",
                               observables="histogram = true", ensemble="realisations = 4\nblock = 2",
                               output=str(tmp_path / "q.h5")))
    run_in_process(s)
    with open_result(s.output) as f:
        a = f.attrs
        assert a["model_q_dist"] == "uniform" and a["model_q_lo"] == 0.1 and a["model_q_hi"] == 0.9
        assert a["model_q_mean"] == pytest.approx(0.5) and a["model_q_variance"] == pytest.approx(0.8**2 / 12)
