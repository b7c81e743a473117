"""The models mcwave simulates, one module each, behind the interface of `base.Model`."""


def model_for(scene):
    """The Model object that simulates `scene`."""
    from .threeleg import ThreeLegModel

    classes = {"threeleg": ThreeLegModel}
    if scene.kind not in classes:
        from ..errors import SceneError

        raise SceneError(f"model.kind: {scene.kind!r} is not implemented yet")
    return classes[scene.kind](scene)
