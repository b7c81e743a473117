"""Exceptions a user can act on. The CLI turns each into one line and exit code 2."""


class McwaveError(Exception):
    """Base class: the message is the whole story, printed as one line."""


class SceneError(McwaveError):
    """A scene is malformed or asks for something impossible; the message names the key."""


class RunError(McwaveError):
    """A run could not go on (non-finite values, a failed rank, an output problem)."""
