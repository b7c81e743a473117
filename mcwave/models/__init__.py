"""The models mcwave simulates, one module each, behind the interface of `base.Model`."""


def model_for(scene):
    """The Model object that simulates `scene`."""
    from .pile import PileModel
    from .qmodel import QModel
    from .threeleg import ThreeLegModel
    from .wave import WaveModel

    return {"threeleg": ThreeLegModel, "qmodel": QModel, "wave": WaveModel,
            "pile": PileModel}[scene.kind](scene)
