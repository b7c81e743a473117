"""The environment variables mcwave reads, validated like scene keys.

    MCWAVE_MEMORY_LIMIT   bytes a run may use (a positive finite number, e.g. 8e9); unset or
                          empty: the memory available (MemAvailable)
    MCWAVE_VECTOR_BITS    256: keep numba's 256-bit vectors on AVX-512 hosts (mcwave/vectors.py,
                          read at import); unset or empty: the full width
    MCWAVE_INJECT_FAULT   "raise:B", "exit:B" or "signal:B" (B a block id or "final"): fault
                          injection for the failure tests (plan.inject_fault); unset in real runs

`check()` raises SceneError("NAME: ...") for a value mcwave would misread; every Plan calls
it, so a scene is refused, before any work, exactly as for a bad key.
"""
import math
import os

from .errors import SceneError, shorten

MEMORY_LIMIT = "MCWAVE_MEMORY_LIMIT"
VECTOR_BITS = "MCWAVE_VECTOR_BITS"
INJECT_FAULT = "MCWAVE_INJECT_FAULT"
FAULTS = ("raise", "exit", "signal")


def _value(name):
    """The variable's value, or None when it is unset or empty."""
    value = os.environ.get(name)
    return value if value else None


def _refuse(name, value, expected):
    raise SceneError(f"{name}: expected {expected}, got {shorten(repr(value))}")


def memory_limit():
    """MCWAVE_MEMORY_LIMIT in bytes, or None when not set."""
    value = _value(MEMORY_LIMIT)
    if value is None:
        return None
    expected = "a positive number of bytes (e.g. 8e9 or 8589934592, no unit)"
    try:
        limit = float(value.strip())
    except ValueError:
        _refuse(MEMORY_LIMIT, value, expected)
    if not (math.isfinite(limit) and limit > 0):
        _refuse(MEMORY_LIMIT, value, expected)
    return limit


def vector_bits():
    """MCWAVE_VECTOR_BITS as an int (256), or None when not set."""
    value = _value(VECTOR_BITS)
    if value is None:
        return None
    if value.strip() != "256":
        _refuse(VECTOR_BITS, value, "256 (keep 256-bit vectors) or unset (the full width)")
    return 256


def inject_fault():
    """MCWAVE_INJECT_FAULT as (how, where), or None when not set."""
    value = _value(INJECT_FAULT)
    if value is None:
        return None
    how, _, where = value.partition(":")
    if how not in FAULTS or not (where == "final" or (where.isascii() and where.isdigit())):
        _refuse(INJECT_FAULT, value, f'HOW:WHERE with HOW one of {", ".join(FAULTS)} and WHERE a block id '
                f'or "final"')
    return how, where


def check():
    """Validate every variable mcwave reads."""
    memory_limit()
    vector_bits()
    inject_fault()
