"""Every file mcwave writes opens in xarray (issue 15): named dimensions and coordinates
on every group, no phony dimension and no warning, 0-d scalars, UDUNITS units, the
scene's parameters as root attributes, and the very numbers h5py reads; `mcwave show`
prints each kind of file, quietly when its reader goes away."""
import argparse
import os
import re
import subprocess
import warnings

import h5py
import numpy as np
import pytest
from conftest import BIN, run_in_process, scene_text

from mcwave import cli, store
from mcwave.models import model_for
from mcwave.scene import parse_scene
from mcwave.summary import dims

xr = pytest.importorskip("xarray")

LOADS = 'point = 1.0\ngravity = 1.0\noverload = {dist = "uniform", lo = 0.0, hi = 2.0}'
EVERY = "depths = [12, 24]\nresponse = true\nnegative = true\nhistogram = true\ncorrelation = true"
MODELS = {"wave": 'kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.2, ell = 2, tau = 2}',
          "threeleg": 'kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
          "qmodel": 'kind = "qmodel"\nq = {dist = "uniform", lo = 0.0, hi = 1.0}'}
PILE = scene_text('kind = "pile"\nphi = 30.0\nclosure = "fpa"\ncourant = 0.8\n'
                  'noise = {amplitude = 0.5, ell = 4, tau = 4}',
                  lattice="width = 96\ndepth = 40", load="gravity = 1.0",
                  observables="depths = [10, 20, 40]\nprofile = true\nnegative = true",
                  ensemble="realisations = 16\nblock = 4\nseed = 45", output="pile.h5")
CONE = PILE.replace('closure = "fpa"', 'closure = "fpa"\ngeometry = "cone"\nhoop = "radial"')
COST = scene_text('kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.3, ell = 4, tau = 3}',
                  lattice="width = 240\ndepth = 60", load="point = 1.0\npoint_width = 3.0",
                  observables="depths = [30, 60]\nresponse = true",
                  ensemble="realisations = 256\nblock = 16\nseed = 5", output="w.h5")
UDUNITS = re.compile(r"^(1|[A-Za-z]+-?\d*([ .][A-Za-z]+-?\d*)*)$")   # "1", "s", "s-1", "m.s-2", ...
FALLBACK = re.compile(r"phony_dim|_dim\d+$")                         # unnamed axes (store.write_group)


def _tool(module, argv):
    from mpi4py import MPI

    p = argparse.ArgumentParser()
    module.configure(p)
    return module.main(p.parse_args(argv), MPI.COMM_WORLD)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One file of every kind mcwave writes: a run of each model with every observable, a
    pile, a check, a coverage and a cost file; {kind: (path, scene or None)}."""
    from mcwave import check, cost

    d = tmp_path_factory.mktemp("files")
    out = {}
    for kind, model in MODELS.items():
        s = parse_scene(scene_text(model, lattice="width = 160\ndepth = 24", load=LOADS, observables=EVERY,
                                   ensemble="realisations = 32\nblock = 8\nseed = 3", output=str(d / f"{kind}.h5")))
        run_in_process(s)
        out[kind] = (s.output, s)
    s = parse_scene(PILE.replace('"pile.h5"', f'"{d / "pile.h5"}"'))
    run_in_process(s)
    out["pile"] = (s.output, s)
    s = parse_scene(CONE.replace('"pile.h5"', f'"{d / "cone.h5"}"'))
    run_in_process(s)
    out["cone"] = (s.output, s)
    cwd = os.getcwd()
    os.chdir(d)
    try:
        assert _tool(check, ["--quick", "--only", "threeleg", "--scale", "0.0625", "--output", "check.h5"]) in (0, 4)
        assert _tool(check, ["--coverage", "--seeds", "4", "--only", "qmodel_correlation", "--scale", "0.25",
                             "--output", "coverage.h5"]) in (0, 4)
        (d / "w.toml").write_text(COST)
        assert _tool(cost, ["w.toml", "--quick", "--output", "cost.h5"]) == 0
    finally:
        os.chdir(cwd)
    out.update({k: (str(d / f"{k}.h5"), None) for k in ("check", "coverage", "cost")})
    return out


def _tree(path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tree = xr.open_datatree(path, engine="h5netcdf")
    assert not caught, [str(w.message) for w in caught]
    return tree


def _values(ds):
    v = ds[()]
    if h5py.check_string_dtype(ds.dtype):
        return np.asarray(ds.asstr()[()], dtype=object)
    return v


@pytest.mark.parametrize("kind", ["wave", "threeleg", "qmodel", "pile", "cone", "check", "coverage", "cost"])
def test_every_group_opens_with_named_dimensions_and_the_same_numbers(files, kind):
    path, _ = files[kind]
    tree = _tree(path)
    seen = 0
    with h5py.File(path, "r") as f:
        for node in tree.subtree:
            ds = node.to_dataset(inherit=False)
            assert not [d for d in ds.dims if FALLBACK.search(str(d))], (node.path, dict(ds.sizes))
            for name, var in ds.variables.items():
                h = f[f"{node.path.rstrip('/')}/{name}"]
                assert var.dims == tuple(dims(h)), (node.path, name)
                want = _values(h)
                if want.dtype == object:
                    assert list(var.values.ravel()) == list(want.ravel()), (node.path, name)
                else:
                    np.testing.assert_array_equal(var.values, want, err_msg=f"{node.path}/{name}")
                units = var.attrs.get("units")
                assert units is None or UDUNITS.match(units), (node.path, name, units)
                seen += 1
    assert seen >= 3
    # the one-group reader gives the same named dimensions
    g = {"wave": "response", "threeleg": "response", "qmodel": "histogram", "pile": "profile", "cone": "profile",
         "check": "table", "coverage": "qmodel_correlation", "cost": "statistical"}[kind]
    one = xr.open_dataset(path, engine="h5netcdf", group=g)
    assert one.sizes == tree[g].to_dataset(inherit=False).sizes and not [d for d in one.dims if "phony" in d]


@pytest.mark.parametrize("kind", ["wave", "threeleg", "qmodel"])
def test_run_file_dims_coordinates_units_and_attributes(files, kind):
    path, scene = files[kind]
    m = model_for(scene)
    t = _tree(path)
    r = t["response"]
    assert r["G"].dims == ("depth", "x") and r["G_stderr"].dims == ("depth", "x")
    np.testing.assert_array_equal(r["depth"].values, scene.observables.depths)
    np.testing.assert_array_equal(r["x"].values, (np.arange(m.L) - m.centre) * m.dx)
    assert "z" in r.coords and r["z"].dims == ("depth",)
    np.testing.assert_allclose(r["z"].values, np.asarray(scene.observables.depths) * m.dz)
    assert r["x"].attrs["units"] == "1" and r["x"].attrs["scene_units"] == "length"
    assert r["G"].attrs["scene_units"] == "1/length" and "G_stderr" in r["G"].attrs["ancillary_variables"]
    np.testing.assert_allclose(r["G"].sel(depth=24).sum("x"), 1.0, rtol=1e-12)    # E7, by label
    scalars = ("c_R", "c0", "peak_speed", "variance_growth_rate") if m.has_rays else ("variance_growth_rate",)
    assert all(r[k].dims == () for k in scalars)
    h = t["histogram"]
    assert h["P"].dims == ("depth", "bin") and h["counts"].dims == ("depth", "slot") and h["edges"].dims == ("edge",)
    np.testing.assert_allclose(h["bin"].values, 0.5 * (h["edges"].values[1:] + h["edges"].values[:-1]))
    assert t["correlation"]["C"].dims == ("depth", "D")
    d = t["diagnostics"]
    assert d["conservation"].dims == ("depth", "channel") and list(d["channel"].values) == ["point", "body", "fluct"]
    assert t["negative"]["point_stress"].dims == ("depth",)
    assert t["ensemble"]["group_blocks"].dims == ("group",)
    assert t["groups/response/G@1"]["mean"].dims == ("group", "x") and t["groups/response/G@1"]["n"].dims == ("group",)
    assert t["groups/negative/point.stress@0"]["mean"].dims == ("group", "level")
    s = t["summary"].to_dataset()
    assert set(s.dims) == {"row"} and s.sizes["row"] > 5 and s["reference_exact"].dtype == bool
    assert "c_R" in " ".join(s["label"].values) or not m.has_rays
    # the scene's parameters are the root's attributes, as plain numbers and text
    a = t.attrs
    assert a["format_version"] == store.FORMAT_VERSION and a["model_kind"] == kind and a["model"] == kind
    assert a["lattice_width"] == 160 and a["load_gravity"] == 1.0 and a["model_dx"] == m.dx
    for k, v in a.items():
        assert isinstance(v, (str, int, float, np.integer, np.floating, np.bool_, np.ndarray)), (k, type(v))
        assert not isinstance(v, (bytes, np.bytes_)) and type(v) is not np.str_, k
        assert not (isinstance(v, np.ndarray) and v.dtype.kind in "OSU"), k


def test_pile_file(files):
    path, scene = files["pile"]
    p = _tree(path)["profile"]
    assert p["szz"].dims == ("depth", "x") and p["negative_frequency"].dims == ("depth", "x")
    assert {"z", "xi"} <= set(p.coords) and p["xi"].dims == ("depth", "x")
    np.testing.assert_array_equal(p["depth"].values, [10, 20, 40])
    assert p["load"].attrs["scene_units"] == "force/length" and p["szz"].attrs["scene_units"] == "stress"
    assert _tree(path)["diagnostics"]["surface_loss"].dims == ("depth", "channel")
    assert p["yield"].dims == ("depth", "x") and p["plastic_edge"].dims == ("depth",)


def test_cone_file(files):
    """A cone's file: the same profile section, its load in force units, the geometry and hoop
    closure among the scene's attributes and the profile's."""
    path, scene = files["cone"]
    t = _tree(path)
    p = t["profile"]
    assert p["szz"].dims == ("depth", "x") and p["yield_exact"].dims == ("depth", "x")
    assert p["load"].attrs["scene_units"] == "force" and p["szz_clean"].dims == ("depth", "x")
    assert t.attrs["model_geometry"] == "cone" and t.attrs["model_hoop"] == "radial"
    assert p.attrs["geometry"] == "cone" and p.attrs["hoop"] == "radial"
    np.testing.assert_allclose(p["load"].values + p["surface_loss"].values, p["load_exact"].values, rtol=1e-13)


def test_check_coverage_and_cost_files(files):
    c = _tree(files["check"][0])
    assert c.attrs["format"] == "mcwave-check" and c["table"].to_dataset()["verdict"].dims == ("row",)
    g = c["checks/threeleg"]
    assert g["G"].dims == ("x",) and g["windows"].dims == ("window", "bound") and "x" in g.coords
    v = _tree(files["coverage"][0])["qmodel_correlation"]
    np.testing.assert_array_equal(v["seed"].values, 20000 + np.arange(4))
    assert v["correlation.central_height"]["values"].dims == ("seed",)
    s = _tree(files["cost"][0])
    st = s["statistical"]
    assert st["stderr"].dims == ("quantity", "realisations") and "response.c_R" in list(st["quantity"].values)
    assert st["core_seconds"].attrs["units"] == "s" and "core_seconds" in st.coords
    assert s["discretisation"]["level"].values.tolist() == [1, 2]
    assert s["discretisation/response.c_R"]["diffs"].dims == ("step",)


@pytest.mark.parametrize("kind,words", [("wave", "status complete, seed 3"), ("pile", "profile"),
                                        ("check", "mcwave check (quick suite"), ("coverage", "scatter over seeds"),
                                        ("cost", "what accuracy costs")])
def test_show_prints_every_kind_of_file(files, kind, words, capsys):
    assert cli.main(["show", files[kind][0]]) == 0
    out, err = capsys.readouterr()
    assert err == "" and words in out and "(complete)" not in out
    assert out.splitlines()[0].startswith(files[kind][0])


def test_show_ends_quietly_when_its_reader_goes_away(files, tmp_path):
    """`mcwave show FILE | head -1` exits 0 without a word on stderr, whatever the file."""
    for kind in ("check", "coverage", "cost"):
        p = subprocess.Popen([os.path.join(BIN, "mcwave"), "show", files[kind][0]], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        p.stdout.close()
        with p.stderr:
            err = p.stderr.read()
        assert p.wait(timeout=60) == 0 and err == "", (kind, err)
    r = subprocess.run(["bash", "-c", f'"{BIN}/mcwave" show "{files["cost"][0]}" | head -1; exit ${{PIPESTATUS[0]}}'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stderr == "" and r.stdout.startswith(files["cost"][0])


def test_a_format_2_file_is_shown_and_refused_for_resume(files, tmp_path, capsys):
    """Format 2 (the compound /summary table): show still reads it; --resume refuses it."""
    import shutil

    from mcwave.errors import RunError
    from mcwave.runner import check_resumable

    path, scene = files["wave"]
    old = str(tmp_path / "v2.h5")
    shutil.copy(path, old)
    with h5py.File(old, "a") as f:
        rows = store.read_table(f["summary"])
        del f["summary"]
        dt = np.dtype([(c, h5py.string_dtype() if k == "str" else k) for c, k in store.SUMMARY_COLUMNS])
        f.create_dataset("summary", data=np.array([tuple(r[c] for c, _ in store.SUMMARY_COLUMNS) for r in rows], dt))
        f.attrs["format_version"] = 2
    assert cli.main(["show", old]) == 0
    out = capsys.readouterr().out
    assert "c_R (second moments" in out and "negative stress (point)" in out
    with pytest.raises(RunError, match="has format_version 2, unknown to this mcwave \\(which writes 3\\)"):
        check_resumable(old, scene)


def test_write_group_names_every_axis_even_when_declared_wrong(tmp_path):
    """A wrong declaration costs a generic name, never the file: an axis of another length
    than its dimension, one named after a variable, dims of the wrong length."""
    from mcwave.store import Var, write_group

    path = str(tmp_path / "w.h5")
    with h5py.File(path, "w") as f:
        write_group(f.create_group("g"), {
            "a": Var(np.ones((2, 3)), ("depth", "x")), "x": Var(np.arange(3.0), ("x",)),
            "b": Var(np.zeros(4), ("x",)), "c": Var(np.zeros(2), ("a",)), "d": Var(np.zeros((2, 2)), ("depth",)),
            "s": Var(1.5), "z": Var(np.arange(2.0) * 0.5, ("depth",))}, coords=("z",))
    g = _tree(path)["g"]
    assert g["a"].dims == ("depth", "x") and g["x"].values.tolist() == [0.0, 1.0, 2.0]
    assert g["b"].dims == ("b_dim0",) and g["c"].dims == ("c_dim0",) and g["d"].dims == ("d_dim0", "d_dim1")
    assert g["s"].dims == () and float(g["s"]) == 1.5 and "z" in g.coords and g["z"].dims == ("depth",)


def test_show_refuses_an_older_check_coverage_or_cost_file_in_one_line(files, tmp_path, capsys):
    import shutil

    for kind in ("check", "coverage", "cost"):
        old = str(tmp_path / f"{kind}1.h5")
        shutil.copy(files[kind][0], old)
        with h5py.File(old, "a") as f:
            del f.attrs["format_version"]              # the layout before format_version 2
        assert cli.main(["show", old]) == 2
        err = capsys.readouterr().err
        shows = 3 if kind == "coverage" else 2         # coverage 3: the pooled quantities
        assert err == (f"mcwave: error: {old}: an mcwave {kind} file of format_version 1; "
                       f"this mcwave shows version {shows}\n")
