"""Typed access to a parsed TOML table, with errors that name the key.

Every getter takes the table, the key and the dotted path of the table, and raises
`SceneError("path.key: ...")`. `Table` remembers which keys were read so that
`finish()` can reject the unknown ones.
"""
import math
import re

from .errors import SceneError, is_control, printable, shorten

_MISSING = object()
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]{1,60}")


def _describe(value):
    """A value as a message shows it: short, on one line."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value) if len(value) <= 60 and printable(value) == value else f"'{shorten(value)}'"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, int) and abs(value) >= 10**60:
        return "an integer of more than 60 digits"
    return str(value)


def _number(value):
    """A number inside a range message, as %g."""
    return _describe(value) if isinstance(value, int) and abs(value) >= 10**60 else f"{value:g}"


def _key_text(name):
    """A key as a message shows it: bare if TOML allows it bare, else quoted, escaped and cut."""
    return name if _BARE_KEY.fullmatch(name) else f'"{shorten(name)}"'


class Table:
    """A TOML table under a dotted `path`, read key by key."""

    def __init__(self, data, path):
        if not isinstance(data, dict):
            raise SceneError(f"{path}: expected a table, got {_describe(data)}")
        self.data = data
        self.path = path
        self.seen = set()

    def key(self, name):
        name = _key_text(name)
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
        """A string without control characters (no NUL, newline, escape, ...: they would end a
        path early, or rewrite the terminal a summary is printed on; a tab is allowed)."""
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise SceneError(f"{self.key(name)}: expected a string, got {_describe(value)}")
        if choices is not None and value not in choices:
            raise SceneError(f"{self.key(name)}: {_describe(value)} is not one of {', '.join(map(repr, choices))}")
        bad = next((i for i, ch in enumerate(value) if ch != "\t" and is_control(ch)), None)
        if bad is not None:
            raise SceneError(f"{self.key(name)}: must not contain control characters, got "
                             f"'{printable(value[bad])}' at position {bad} of {_describe(value)}")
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
        value = _float(value)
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
        a, b = _float(value[0]), _float(value[1])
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


def _float(value):
    """float(value), infinite for an integer too large for a float (TOML integers are unbounded)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _check_range(key, value, lo, hi):
    if lo is not None and value < lo:
        raise SceneError(f"{key}: must be >= {lo:g}, got {_number(value)}")
    if hi is not None and value > hi:
        raise SceneError(f"{key}: must be <= {hi:g}, got {_number(value)}")
