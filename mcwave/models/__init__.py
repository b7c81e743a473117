"""The models mcwave simulates, one module each, behind the interface of `base.Model`.

MODELS maps each scene `model.kind` to its Model class (imported when first needed: the
kernels compile on import); the scene side of a model, its spec and the parser of its
[model] table, is scene.MODEL_SPECS.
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
