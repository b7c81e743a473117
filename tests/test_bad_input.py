"""Bad input: a corpus of malformed and hostile scenes, and random scene dictionaries.
Each input either runs or gets one line naming the problem and exit code 2 - never a
traceback - and nothing is written for a refused scene."""
import glob
import os

import numpy as np
import pytest
from conftest import mcwave, run_in_process
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mcwave import cli, tomlw
from mcwave.errors import MESSAGE_LIMIT, SceneError, one_line
from mcwave.scene import MAX_SCENE_BYTES, TINY_LOAD, load_scene, parse_scene

CORPUS = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "bad_scenes", "*.toml")))


def expectation(path):
    with open(path, "rb") as f:
        first = f.readline().decode()
    assert first.startswith("# expect: "), path
    return first[len("# expect: "):].strip()


def test_corpus_is_large():
    assert len(CORPUS) >= 30


def listing(d):
    return sorted(os.listdir(d))


@pytest.mark.parametrize("path", CORPUS, ids=lambda p: os.path.basename(p)[:-5])
def test_bad_scene_gets_one_line_and_exit_2(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a plain file where a directory should be")
    before = listing(tmp_path)
    rc = cli.main(["run", path])
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("mcwave: error: "), err
    assert "Traceback" not in err
    assert expectation(path) in err, err
    assert listing(tmp_path) == before          # nothing written


@pytest.mark.mpi
def test_bad_scenes_under_mpirun(tmp_path):
    """Under mpirun every rank refuses, only rank 0 speaks, and nothing hangs."""
    for name in ("wave_cfl", "memory_huge_lattice", "syntax_duplicate_key", "output_is_a_directory"):
        path = os.path.join(os.path.dirname(__file__), "bad_scenes", name + ".toml")
        r = mcwave(["run", path], cwd=tmp_path, np_=2, timeout=60)
        assert r.returncode == 2, (name, r.stderr)
        assert r.stderr.count("\n") == 1 and expectation(path) in r.stderr
        assert listing(tmp_path) == []


# ------------------------------------------------------------------ property test


def toml_text(d):
    return tomlw.dumps(d)


junk = st.one_of(st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
                 st.booleans(), st.text(st.characters(min_codepoint=32, max_codepoint=0x2FF), max_size=6),
                 st.lists(st.integers(-5, 60), max_size=4))
unit_interval = st.floats(0.0, 1.0)
small_int = st.one_of(st.integers(-3, 300), junk)
unit = st.one_of(unit_interval, unit_interval, st.floats(-0.5, 1.5), junk)
dist = st.one_of(st.fixed_dictionaries({"dist": st.sampled_from(["uniform", "fixed", "gauss"]),
                                        "lo": unit, "hi": unit}),
                 st.fixed_dictionaries({"dist": st.just("fixed"), "value": unit}), junk)
model = st.one_of(
    st.fixed_dictionaries({"kind": st.just("threeleg")},
                          optional={"p": dist, "tan_psi": unit,
                                    "rearrange": st.one_of(st.sampled_from(["none", "drop_tensile"]), junk)}),
    st.fixed_dictionaries({"kind": st.just("qmodel")}, optional={"q": dist}),
    st.fixed_dictionaries({"kind": st.just("wave")},
                          optional={"courant": unit, "c0": unit, "noise": st.one_of(
                              st.fixed_dictionaries({}, optional={"amplitude": unit, "ell": small_int,
                                                                  "tau": st.one_of(small_int, st.just("frozen"))}),
                              junk)}),
    st.fixed_dictionaries({"kind": st.text(max_size=8)}))
valid_model = st.one_of(
    st.fixed_dictionaries({"kind": st.just("threeleg")},
                          optional={"p": st.tuples(unit_interval, unit_interval).map(
                              lambda t: {"dist": "uniform", "lo": min(t), "hi": max(t)}),
                              "tan_psi": st.floats(0.2, 3.0)}),
    st.fixed_dictionaries({"kind": st.just("qmodel")},
                          optional={"q": st.tuples(unit_interval, unit_interval).map(
                              lambda t: {"dist": "uniform", "lo": min(t), "hi": max(t)})}),
    st.fixed_dictionaries({"kind": st.just("wave"), "courant": st.floats(0.1, 0.7),
                           "noise": st.fixed_dictionaries({"amplitude": st.floats(0.0, 0.9),
                                                           "ell": st.sampled_from([1, 2, 4]),
                                                           "tau": st.one_of(st.integers(1, 5),
                                                                            st.just("frozen"))})}))
valid_scenes = st.fixed_dictionaries({
    "model": valid_model,
    "lattice": st.fixed_dictionaries({"width": st.sampled_from([128, 200, 256]), "depth": st.integers(1, 30)}),
    "load": st.fixed_dictionaries({"point": st.floats(0.1, 10.0)},
                                  optional={"gravity": st.floats(0.0, 2.0), "point_width": st.floats(0.0, 3.0),
                                            "overload": st.just({"dist": "uniform", "lo": 0.0, "hi": 2.0})}),
    "observables": st.fixed_dictionaries({"response": st.just(True)},
                                         optional={"negative": st.booleans(), "correlation": st.one_of(
                                             st.booleans(), st.just({"channels": ["fluct", "body"]}))}),
    "ensemble": st.fixed_dictionaries({"realisations": st.integers(1, 6), "block": st.integers(1, 4),
                                       "seed": st.integers(0, 2**63 - 1)})})
size = st.one_of(st.integers(100, 400), st.integers(100, 400), st.integers(-3, 120), junk)
layers = st.one_of(st.integers(1, 40), st.integers(1, 40), st.integers(-3, 60), junk)
scene_dicts = st.fixed_dictionaries(
    {"model": model,
     "lattice": st.one_of(st.fixed_dictionaries({"width": size, "depth": layers}),
                          st.fixed_dictionaries({}, optional={"width": size, "depth": layers}), junk),
     "load": st.fixed_dictionaries({}, optional={"point": unit, "gravity": unit, "point_width": unit,
                                                 "overload": dist}),
     "observables": st.fixed_dictionaries({}, optional={
         "response": st.one_of(st.booleans(), junk, st.fixed_dictionaries({}, optional={
             "background": st.one_of(st.sampled_from(["none", "body", "gravity"]), junk)})),
         "negative": st.booleans(),
         "histogram": st.one_of(st.booleans(), st.fixed_dictionaries({}, optional={"bins": small_int})),
         "correlation": st.one_of(st.booleans(), st.fixed_dictionaries({}, optional={
             "channels": st.one_of(st.lists(st.sampled_from(["fluct", "body", "point"]), max_size=3), junk)})),
         "depths": st.lists(st.integers(-2, 70), max_size=3)}),
     "ensemble": st.fixed_dictionaries({}, optional={"realisations": st.integers(-2, 6),
                                                    "block": st.integers(-1, 4), "seed": small_int})},
    optional={"extra": junk, "run": st.fixed_dictionaries({}, optional={"checkpoint_every": unit})})


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(scene_dicts, valid_scenes))
def test_random_scenes_validate_or_refuse_cleanly(d):
    """parse_scene either returns a Scene or raises SceneError with one line naming a key."""
    try:
        scene = parse_scene(toml_text(d), source="random.toml")
    except SceneError as e:
        msg = str(e)
        assert msg.startswith("random.toml: ") and "\n" not in msg
        return
    assert scene.lattice.width >= 4 and scene.ensemble.realisations >= 1


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(valid_scenes)
def test_random_valid_scenes_run(tmp_path, d):
    """Scenes that validate also run to a result file (small by construction)."""
    d = dict(d)
    d["output"] = {"path": str(tmp_path / "random.h5")}
    text = toml_text(d)
    try:
        parse_scene(text)
    except SceneError:
        return
    path = tmp_path / "random.toml"
    path.write_text(text)
    rc = cli.main(["run", "--quiet", "--force", str(path)])
    assert rc == 0
    assert (tmp_path / "random.h5").exists()


# ------------------------------------------------------------------ hostile command lines, files, environments

GOOD = """[model]
kind = "threeleg"
p = { dist = "uniform", lo = 0.0, hi = 1.0 }
[lattice]
width = 128
depth = 20
[load]
point = 1.0
[observables]
response = true
[ensemble]
realisations = 16
block = 8
[output]
path = "out.h5"
"""


def refused(rc, out, err, expect):
    """Exit 2, one bounded line naming the problem, nothing on stdout."""
    assert rc == 2, err
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("mcwave: error: "), err
    assert len(err) <= len("mcwave: error: \n") + MESSAGE_LIMIT, len(err)
    assert "Traceback" not in err
    assert expect in err, err


def run_cli(args, capsys):
    rc = cli.main(args)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("target", ["response=1", ".c_R=1", "response.=1", "response.c_R.x=1", "=1",
                                    "response.c_R=abc", "response.c_R=nan%", "response.c_R=-1"])
def test_malformed_target_gets_one_line(target, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "g.toml").write_text(GOOD)
    refused(*run_cli(["run", "--target", target, "g.toml"], capsys), "--target: expected OBSERVABLE.NAME=")
    assert listing(tmp_path) == ["g.toml"]


# the MCWAVE_* environment variables: tests/test_config.py


def test_scene_that_is_not_a_regular_file_is_refused_unread(tmp_path, monkeypatch, capsys):
    """A FIFO without a writer (used to hang), a device that reads without end, a directory."""
    monkeypatch.chdir(tmp_path)
    os.mkfifo(tmp_path / "fifo.toml")
    os.mkdir(tmp_path / "dir.toml")
    for path, expect in (("fifo.toml", "fifo.toml: cannot read scene (not a regular file)"),
                         ("/dev/zero", "/dev/zero: cannot read scene (not a regular file)"),
                         ("dir.toml", "dir.toml: cannot read scene (a directory)"),
                         ("a\x00b.toml", "a\\x00b.toml: cannot read scene (the file name contains a NUL"),
                         ("no\nwhere.toml", "no\\nwhere.toml: cannot read scene (No such file")):
        refused(*run_cli(["run", path], capsys), expect)
    assert listing(tmp_path) == ["dir.toml", "fifo.toml"]


def test_scene_larger_than_the_limit_is_refused_unread(tmp_path, monkeypatch, capsys):
    """A 50 MB key: refused by its size before it is read."""
    monkeypatch.chdir(tmp_path)
    with open(tmp_path / "big.toml", "w") as f:
        f.write(GOOD + '"' + "k" * 50_000_000 + '" = 1\n')
    refused(*run_cli(["run", "big.toml"], capsys), f"more than the limit of {MAX_SCENE_BYTES} (1 MiB)")
    (tmp_path / "edge.toml").write_text(GOOD + "#" * (MAX_SCENE_BYTES - len(GOOD) - 1) + "\n")
    assert os.path.getsize(tmp_path / "edge.toml") == MAX_SCENE_BYTES
    assert load_scene(str(tmp_path / "edge.toml")).lattice.width == 128      # the limit itself is allowed


def test_long_key_gives_a_bounded_line():
    with pytest.raises(SceneError) as e:
        parse_scene(GOOD + '"' + "k\\n" * 400_000 + '" = 1\n', source="long.toml")
    msg = one_line(e.value)
    assert "\n" not in str(e.value) and len(str(e.value)) < 200 and msg.endswith("unknown key")


def test_one_line_escapes_and_cuts():
    assert one_line("a\nb\x00c\x1b[2J\u2028") == "a\\nb\\x00c\\x1b[2J\\u2028"
    long = "file.toml: " + "x" * 10_000 + ": unknown key"
    cut = one_line(long)
    assert len(cut) == MESSAGE_LIMIT and cut.startswith("file.toml: ") and cut.endswith(": unknown key")


def test_long_path_gives_a_bounded_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    refused(*run_cli(["run", "d/" * 3000 + "s.toml"], capsys), "cannot read scene")


@pytest.mark.parametrize("args, expect", [
    (["run", "--max-time", "abc"], "argument --max-time: invalid float value: 'abc' (see mcwave run --help)"),
    (["run", "--checkpoint-every"], "argument --checkpoint-every: expected one argument"),
    (["run", "--bogus", "x.toml"], "unrecognized arguments: --bogus"),
    (["show"], "the following arguments are required: file"),
])
def test_argparse_errors_are_one_line(args, expect, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        cli.main(args)
    out, err = capsys.readouterr()
    refused(e.value.code, out, err, expect)


@pytest.mark.mpi
def test_argparse_error_under_mpirun_is_one_line_from_rank_0(tmp_path):
    r = mcwave(["run", "--max-time", "abc"], cwd=tmp_path, np_=2, timeout=60)
    refused(r.returncode, r.stdout, r.stderr, "argument --max-time: invalid float value")


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("result")
    (d / "g.toml").write_text(GOOD.replace('"out.h5"', f'"{d / "out.h5"}"'))
    assert cli.main(["run", "--quiet", str(d / "g.toml")]) == 0
    return d / "out.h5"


def damaged_copy(src, dst, edit):
    import shutil

    import h5py

    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        edit(f)
    return str(dst)


def test_show_refuses_incomplete_or_special_files(result_file, tmp_path, monkeypatch, capsys):
    import h5py

    monkeypatch.chdir(tmp_path)
    no_timing = damaged_copy(result_file, tmp_path / "no_timing.h5", lambda f: f.__delitem__("timing"))
    summary_group = damaged_copy(result_file, tmp_path / "summary.h5",
                                 lambda f: (f.__delitem__("summary"), f.create_group("summary")))
    summary_number = damaged_copy(result_file, tmp_path / "number.h5",
                                  lambda f: (f.__delitem__("summary"), f.create_dataset("summary", data=1.0)))
    with h5py.File(tmp_path / "bare.h5", "w") as f:
        f.attrs["format"] = "mcwave-result"
    os.mkfifo(tmp_path / "fifo.h5")
    before = {p: os.path.getmtime(p) for p in (no_timing, summary_group, summary_number)}
    for path, expect in ((no_timing, "no_timing.h5: not a complete mcwave result file: /timing is missing"),
                         ("bare.h5", "bare.h5: not a complete mcwave result file: attribute /model is missing"),
                         (summary_group, "summary.h5: not a complete mcwave result file: /summary/observable is "
                                         "missing"),
                         (summary_number, "number.h5: damaged mcwave result file"),
                         (".", ".: not a result file (a directory)"),
                         ("fifo.h5", "fifo.h5: not a result file (not a regular file)"),
                         ("/dev/zero", "/dev/zero: not a result file (not a regular file)"),
                         ("nowhere.h5", "nowhere.h5: cannot read result file (No such file")):
        refused(*run_cli(["show", path], capsys), expect)
    assert {p: os.path.getmtime(p) for p in before} == before        # read, never written


def test_show_escapes_control_characters_from_the_file(result_file, tmp_path, capsys):
    path = damaged_copy(result_file, tmp_path / "evil.h5", lambda f: f.attrs.__setitem__("title", "\x1b[2Jgone\n"))
    rc, out, err = run_cli(["show", path], capsys)
    assert rc == 0 and err == ""
    assert "\x1b" not in out and "\\x1b[2Jgone\\n" in out


def test_closed_stdout_ends_quietly(result_file, tmp_path):
    """`mcwave show FILE | head`: the reader goes away; no BrokenPipeError traceback. A run
    whose summary cannot be printed has still written its result (exit 141, as for SIGPIPE)."""
    import subprocess

    from conftest import BIN

    def closed_stdout(args):
        p = subprocess.Popen([os.path.join(BIN, "mcwave")] + args, cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        p.stdout.close()                       # the reader is gone before anything is written
        with p.stderr:
            err = p.stderr.read()
        return p.wait(timeout=60), err

    rc, err = closed_stdout(["show", str(result_file)])
    assert rc == 0 and err == "", err
    (tmp_path / "g.toml").write_text(GOOD)
    rc, err = closed_stdout(["run", "g.toml"])
    assert rc == cli.EXIT_BROKEN_PIPE and err == "", err
    assert (tmp_path / "out.h5").exists()


# ------------------------------------------------------------------ validity at the edges


def test_smallest_point_load_keeps_every_estimate(tmp_path, monkeypatch, capsys):
    """At the limit |point| = width 2^-242 the response per unit load is the one of point = 1:
    conservation to round-off, c_R = c0 as for any load (the bound is sufficient)."""
    import h5py

    monkeypatch.chdir(tmp_path)
    (tmp_path / "one.toml").write_text(GOOD.replace("out.h5", "one.h5"))
    (tmp_path / "tiny.toml").write_text(GOOD.replace("point = 1.0", f"point = {128 * TINY_LOAD!r}")
                                        .replace("out.h5", "tiny.h5"))
    assert cli.main(["run", "--quiet", "one.toml", "tiny.toml"]) == 0
    with h5py.File("one.h5") as a, h5py.File("tiny.h5") as b:
        assert b["diagnostics/conservation"][()].max() < 1e-13
        np.testing.assert_allclose(b["response/G"][()], a["response/G"][()], rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(b["response/c_R"][()], a["response/c_R"][()], rtol=1e-12)
        assert np.isfinite(b["response/c_R_stderr"][()]).all() and b["response/c_R_stderr"][()] > 0


def test_smallest_overload_keeps_the_correlation(tmp_path):
    """The correlation tallies C = y y' and its square: at the smallest overload 2^-242 the
    fourth power is still a normal float, so C and its error bar are those of overload 1
    times 2^-484."""
    def corr(scale):
        s = parse_scene(GOOD.replace("width = 128", "width = 256").replace(
            "point = 1.0", f'point = 1.0\noverload = {{ dist = "uniform", lo = 0.0, hi = {scale!r} }}')
            .replace("response = true", "response = true\ncorrelation = true")
            .replace("out.h5", str(tmp_path / f"c{scale}.h5")))
        sec = {x.name: x for x in run_in_process(s)[2]}["correlation"]
        return sec.quantities["C"]
    one, tiny = corr(1.0), corr(TINY_LOAD)
    np.testing.assert_allclose(tiny.data, one.data * TINY_LOAD**2, rtol=1e-9)
    np.testing.assert_allclose(tiny.stderr, one.stderr * TINY_LOAD**2, rtol=1e-6)
    assert (tiny.stderr[:, 0] > 0).all()


@pytest.mark.parametrize("courant, n", [(0.9, 100), (0.5, 40), (1.0, 1000)])
def test_fpa_phi_limit_is_the_derived_one(courant, n):
    """The profile reads two cells each side of the axis: c n dz / dx > 3/2 at the shallowest
    depth, which for fpa is n courant (1 - sin phi) / sin phi > 3/2. Just below the derived
    phi the scene validates (and covers the cells); just above it is refused naming model.phi."""
    import math

    from mcwave.plan import Plan

    limit = math.degrees(math.asin(1.0 / (1.0 + 1.5 / (courant * n))))
    width = 2 * int(n * 2) + 64

    def scene(phi):
        return parse_scene(f'[model]\nkind = "pile"\nphi = {phi!r}\nclosure = "fpa"\ncourant = {courant}\n'
                           f'[lattice]\nwidth = {width}\ndepth = {n}\n[load]\ngravity = 1.0\n'
                           f'[observables]\ndepths = [{n}]\nprofile = true\n[ensemble]\nrealisations = 1\n'
                           f'[output]\npath = "p.h5"\n', source="p.toml")
    p0, p1 = Plan(scene(limit - 1e-6)).model.pile_cells(n)
    assert p1 - p0 == 4
    with pytest.raises(SceneError, match=r"model\.phi: at the shallowest recorded depth .* needs more than 1.5"):
        Plan(scene(limit + 1e-6))
