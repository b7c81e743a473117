"""The registries: an observable is one class, registered once; everything else (scene
keys, load checks, channels, the models that offer it, targets, cost and coverage
headlines, the result file) follows from its declarations."""
import h5py
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave.errors import SceneError
from mcwave.observables import REGISTRY, register
from mcwave.observables.base import Moments, Observable, key
from mcwave.plan import channel_names, prepare
from mcwave.results import Quantity, Row, Section
from mcwave.scene import parse_scene


class Total(Observable):
    """A toy observable: the total stress of the point channel per realisation at each
    recorded depth, which E7 says is exactly the point load."""

    name = "total"
    estimates = ("total",)
    reads = ("point",)

    @classmethod
    def check(cls, scene):
        if scene.load.point == 0.0:
            raise SceneError("observables.total: needs a point load")

    def new_tally(self):
        return {key("total", di): Moments.empty(()) for di in range(len(self.depths))}

    def tally_bytes(self):
        return 16 * len(self.depths)

    def accumulate(self, tally, di, n, batch):
        s = batch.stress(n)[batch.channel("point")]
        tally[key("total", di)].add(s.sum(axis=0))

    def finalize(self, total, groups):
        n, mean, err = self.moments(total, "total")
        q = {"total": Quantity(mean, "1", "total stress of the point channel", err, n, "standard error", ("depth",))}
        return Section(self.name, q, {}, [Row("total stress, deepest", float(mean[-1]), float(err[-1]),
                                              self.scene.load.point, exact=True)])

    def headline(self, section):
        return [("total", -1, self.scene.load.point)]


@pytest.fixture
def toy():
    register(Total)
    yield Total
    REGISTRY.pop("total")


def toy_scene(tmp_path, observables="total = true", load="point = 2.0"):
    return parse_scene(scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                                  lattice="width = 96\ndepth = 20", load=load,
                                  observables=f"depths = [10, 20]\n{observables}",
                                  ensemble="realisations = 40\nblock = 10\nseed = 1",
                                  output=str(tmp_path / "toy.h5")))


def test_a_toy_observable_is_one_class(tmp_path, toy):
    s = toy_scene(tmp_path)
    assert s.observables.names == ("total",) and s.observables.total is True
    assert channel_names(s) == ("point",)
    _, result, sections = run_in_process(s)
    sec = next(x for x in sections if x.name == "total")
    np.testing.assert_allclose(sec.quantities["total"].data, 2.0, rtol=1e-13)     # E7, per realisation
    with h5py.File(s.output) as f:
        assert f["total/total"].attrs["units"] == "1"
        np.testing.assert_allclose(f["total/total"][()], 2.0, rtol=1e-13)
        assert "total" in f["groups"]


def test_the_toy_is_checked_like_the_others(tmp_path, toy):
    with pytest.raises(SceneError, match="observables.total: needs a point load"):
        toy_scene(tmp_path, load="gravity = 1.0")
    with pytest.raises(SceneError, match="observables.total: expected true or false"):
        toy_scene(tmp_path, observables="total = 3")
    pile = scene_text('kind = "pile"\nphi = 30.0\nclosure = "fpa"', lattice="width = 600\ndepth = 100",
                      load="gravity = 1.0", observables="total = true")
    with pytest.raises(SceneError, match="observables.total: needs a point load"):
        parse_scene(pile)


def test_an_unregistered_key_is_refused(tmp_path):
    with pytest.raises(SceneError, match="observables.total: unknown key"):
        toy_scene(tmp_path)


def test_models_refuse_observables_they_do_not_offer(tmp_path):
    with pytest.raises(SceneError, match="observables.profile: not available for model.kind = 'threeleg'"):
        prepare(toy_scene(tmp_path, observables="profile = true", load="gravity = 1.0"))


def test_register_refuses_what_is_not_an_observable():
    with pytest.raises(ValueError):
        register(object)


@pytest.mark.parametrize("kind", ["threeleg", "qmodel", "wave", "pile"])
def test_a_model_is_one_module(kind):
    """models.MODELS names the class; its module owns the spec, the [model] parser and the
    kernel's Medium, and every shipped scene of that kind parses into the spec of the kind."""
    import pathlib
    import sys

    from mcwave.models import MODELS, model_class, model_for
    from mcwave.sweep import job_from_text

    cls = model_class(kind)
    assert cls.kind == kind and MODELS[kind].startswith(kind + ".")
    module = sys.modules[cls.__module__]
    jobs = pathlib.Path(__file__).parent.parent / "jobs"
    scenes = [p for p in sorted(jobs.rglob("*.toml"))
              if f'kind = "{kind}"' in p.read_text() and "[sweep]" not in p.read_text()]   # a sweep is a queue
    assert scenes
    for path in scenes:
        job = job_from_text(path.read_text(), source=str(path))         # a scene, or a sweep's points
        for scene in getattr(job, "points", (job,)):
            assert scene.kind == kind and type(scene.model).__module__ == module.__name__
            model = model_for(scene)
            assert type(model.medium) is module.Medium and model.medium.key == model.medium_key
