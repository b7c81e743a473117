"""Typed access to a parsed TOML table, with errors that name the key.

Every getter takes the table, the key and the dotted path of the table, and raises
`SceneError("path.key: ...")`. `Table` remembers which keys were read so that
`finish()` can reject the unknown ones.
"""
import math

from .errors import SceneError

_MISSING = object()


def _describe(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    return str(value)


class Table:
    """A TOML table under a dotted `path`, read key by key."""

    def __init__(self, data, path):
        if not isinstance(data, dict):
            raise SceneError(f"{path}: expected a table, got {_describe(data)}")
        self.data = data
        self.path = path
        self.seen = set()

    def key(self, name):
        return f"{self.path}.{name}" if self.path else name

    def has(self, name):
        return name in self.data

    def raw(self, name, default=_MISSING):
        self.seen.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise SceneError(f"{self.key(name)}: missing (required)")
        return default

    def sub(self, name, default=_MISSING):
        """A sub-table; `default` (usually {}) when absent."""
        return Table(self.raw(name, default), self.key(name))

    def string(self, name, default=_MISSING, choices=None):
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise SceneError(f"{self.key(name)}: expected a string, got {_describe(value)}")
        if choices is not None and value not in choices:
            raise SceneError(f"{self.key(name)}: {value!r} is not one of {', '.join(map(repr, choices))}")
        return value

    def boolean(self, name, default=_MISSING):
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise SceneError(f"{self.key(name)}: expected true or false, got {_describe(value)}")
        return value

    def integer(self, name, default=_MISSING, lo=None, hi=None):
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{self.key(name)}: expected an integer, got {_describe(value)}")
        _check_range(self.key(name), value, lo, hi)
        return value

    def number(self, name, default=_MISSING, lo=None, hi=None, lo_open=False):
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{self.key(name)}: expected a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(f"{self.key(name)}: must be finite, got {value}")
        if lo_open and lo is not None and value <= lo:
            raise SceneError(f"{self.key(name)}: must be > {lo:g}, got {value:g}")
        _check_range(self.key(name), value, lo, hi)
        return value

    def int_list(self, name, default=_MISSING, lo=None, hi=None):
        value = self.raw(name, default)
        if not isinstance(value, list) or not value:
            raise SceneError(f"{self.key(name)}: expected a non-empty list of integers, got {_describe(value)}")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int):
                raise SceneError(f"{self.key(name)}: expected integers, got {_describe(v)}")
            _check_range(self.key(name), v, lo, hi)
        return list(value)

    def number_pair(self, name, default=_MISSING):
        value = self.raw(name, default)
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise SceneError(f"{self.key(name)}: expected a list of two numbers, got {_describe(value)}")
        a, b = float(value[0]), float(value[1])
        if not (math.isfinite(a) and math.isfinite(b)):
            raise SceneError(f"{self.key(name)}: must be finite, got [{a}, {b}]")
        if not a < b:
            raise SceneError(f"{self.key(name)}: expected [low, high] with low < high, got [{a:g}, {b:g}]")
        return a, b

    def finish(self):
        """Reject keys that were never read."""
        unknown = [k for k in self.data if k not in self.seen]
        if unknown:
            raise SceneError(f"{self.key(unknown[0])}: unknown key")


def _check_range(key, value, lo, hi):
    if lo is not None and value < lo:
        raise SceneError(f"{key}: must be >= {lo:g}, got {value:g}")
    if hi is not None and value > hi:
        raise SceneError(f"{key}: must be <= {hi:g}, got {value:g}")
