"""Scene validation: every problem is one SceneError naming the key, before any work."""
import pytest
from conftest import scene_text

from mcwave.errors import SceneError
from mcwave.plan import prepare
from mcwave.scene import default_scene_path, load_scene, parse_scene

THREELEG = 'kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}'


def test_default_scene_is_valid_and_shipped():
    s = load_scene(default_scene_path())
    assert s.kind == "threeleg" and s.observables.response
    with open("jobs/default.toml") as a, open(default_scene_path()) as b:
        assert a.read() == b.read()


def test_defaults_filled_in():
    s = parse_scene(scene_text(THREELEG))
    assert s.lattice.boundary == "periodic"
    assert s.observables.depths == (40,)
    assert s.ensemble.n_blocks == 4 and s.ensemble.block_range(3) == (48, 64)
    assert s.model.p.mean == 0.5 and s.model.p.random


@pytest.mark.parametrize("text,key", [
    (scene_text(THREELEG, extra="colour = 1"), "colour: unknown key"),
    (scene_text(THREELEG + "\nspeed = 2"), "model.speed: unknown key"),
    (scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.5}'), "model.p.hi"),
    (scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.6, hi = 0.5}'), "model.p.hi"),
    (scene_text('kind = "threeleg"\np = {dist = "gauss", lo = 0.0}'), "model.p.dist"),
    (scene_text('kind = "threeleg"\ntan_psi = 0'), "model.tan_psi"),
    (scene_text('kind = "threeleg"\ntan_psi = "steep"'), "model.tan_psi: expected a number"),
    (scene_text('kind = "granite"'), "model.kind"),
    (scene_text(THREELEG, lattice="width = 0\ndepth = 10"), "lattice.width"),
    (scene_text(THREELEG, lattice="width = 128\ndepth = -3"), "lattice.depth"),
    (scene_text(THREELEG, lattice="width = 128.5\ndepth = 10"), "lattice.width: expected an integer"),
    (scene_text(THREELEG, lattice="width = 128\ndepth = 10\nboundary = 'open'"), "lattice.boundary"),
    (scene_text(THREELEG, lattice="depth = 10"), "lattice.width: missing"),
    (scene_text(THREELEG, lattice="width = 64\ndepth = 60"), "lattice.width: 64 is too narrow"),
    (scene_text(THREELEG, ensemble="realisations = 0"), "ensemble.realisations"),
    (scene_text(THREELEG, ensemble="block = 8\nbatch = 9"), "ensemble.batch"),
    (scene_text(THREELEG, ensemble="seed = -1"), "ensemble.seed"),
    (scene_text(THREELEG, observables="depths = [10, 5]\nresponse = true"), "observables.depths"),
    (scene_text(THREELEG, observables="depths = [50]\nresponse = true"), "observables.depths"),
    (scene_text(THREELEG, observables="response = 1"), "observables.response: expected true, false or a table"),
    (scene_text(THREELEG, observables="response = false"), "observables: none requested"),
    (scene_text(THREELEG, load="gravity = 1.0"), "observables.response: needs a point load"),
    (scene_text(THREELEG, observables="histogram = true"), "observables.histogram: needs gravity"),
    (scene_text(THREELEG, load="point = nan"), "load.point: must be finite"),
    (scene_text(THREELEG, load="point = 1.0\ngravity = inf"), "load.gravity: must be finite"),
    (scene_text(THREELEG, output=""), "output.path: must not be empty"),
    ("[model\nkind = 1", "TOML syntax error"),
])
def test_bad_scenes_name_the_key(text, key):
    """Refused by the scene's own checks or by the plan's (physics): both name the key."""
    with pytest.raises(SceneError) as e:
        prepare(parse_scene(text, source="bad.toml"))
    msg = str(e.value)
    assert key in msg
    assert msg.startswith("bad.toml: ") and "\n" not in msg


def test_derived_scenes_keep_any_title_and_key():
    """tomlw.derive (what cost, check and sweeps derive scenes with) writes back what it read:
    a multi-line, non-ASCII title, comments dropped, the change applied and nothing else."""
    from mcwave import tomlw

    text = ('title = """two\nlines, ünïcode"""\n# a comment\n[model]\nkind = "wave"\n'
            '[lattice]\nwidth = 64\ndepth = 8\n[load]\npoint = 1.0\n[observables]\nresponse = true\n')
    base = parse_scene(text)
    derived = parse_scene(tomlw.derive(text, {"ensemble.seed": 6}, header="derived\nby a test"))
    assert derived.title == base.title == "two\nlines, ünïcode"
    assert derived.ensemble.seed == 6
    assert derived.replace(ensemble=base.ensemble, text=base.text) == base
