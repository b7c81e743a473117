"""Bad input: a corpus of malformed and hostile scenes, and random scene dictionaries.
Each input either runs or gets one line naming the problem and exit code 2 - never a
traceback - and nothing is written for a refused scene."""
import glob
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mcwave import cli, tomlw
from mcwave.errors import SceneError
from mcwave.scene import parse_scene

from conftest import mcwave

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
    st.fixed_dictionaries({"kind": st.just("threeleg")}, optional={"p": dist, "tan_psi": unit}),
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
                                         optional={"negative": st.booleans(), "correlation": st.booleans()}),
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
         "response": st.one_of(st.booleans(), junk), "negative": st.booleans(),
         "histogram": st.one_of(st.booleans(), st.fixed_dictionaries({}, optional={"bins": small_int})),
         "correlation": st.booleans(), "depths": st.lists(st.integers(-2, 70), max_size=3)}),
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
