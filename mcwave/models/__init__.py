"""The models mcwave simulates, one module each, behind the interface of `base.Model`.

MODELS maps each scene `model.kind` to its Model class, imported when first needed (numba
and the kernels' dispatchers load with it). A model's module holds all of it: the spec (a
frozen dataclass with a `kind`) and `parse_spec`, the parser of its [model] table that
scene.parse_scene calls, the kernels with their `Medium`, and the Model subclass. Adding a
model is one module and its line here.
"""
import importlib

MODELS = {"threeleg": "threeleg.ThreeLegModel", "qmodel": "qmodel.QModel", "wave": "wave.WaveModel",
          "pile": "pile.PileModel"}


def model_class(kind):
    module, name = MODELS[kind].split(".")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def model_for(scene):
    """The Model object that simulates `scene`."""
    return model_class(scene.kind)(scene)
