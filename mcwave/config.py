"""Every MCWAVE_* environment variable mcwave reads, validated like scene keys, and the
vector-width choice; what they decided is stored with every result (provenance()).

    MCWAVE_MEMORY_LIMIT   bytes a run may use (a positive finite number, e.g. 8e9); unset or
                          empty: the memory available (MemAvailable)
    MCWAVE_VECTOR_BITS    256: keep numba's 256-bit vectors on AVX-512 hosts (choose_vector_width,
                          at import); unset or empty: the full width
    MCWAVE_INJECT_FAULT   "raise:B", "exit:B" or "signal:B" (B a block id or "final"): fault
                          injection for the failure tests (fault_hook, plan.inject_fault); unset
                          in real runs
    MCWAVE_PROGRESS_EVERY seconds between progress lines when stderr is not a terminal (a batch
                          log; mcwave.progress), a positive finite number; unset or empty: 60.
                          Display only: not stored with results

`check()` raises SceneError("NAME: ...") for a value mcwave would misread; every Plan calls
it, so a scene is refused, before any work, exactly as for a bad key. It also installs the
fault hook that MCWAVE_INJECT_FAULT asks for: the variable is read there, once per Plan,
never per block.

The vector width. On CPUs with AVX-512, LLVM prefers 256-bit vectors by default
("prefer-256-bit", a guard against clock throttling on early AVX-512 parts). mcwave's
kernels are long streams of 64-bit integer hashing and float arithmetic over the
contiguous realisation axis, and 512-bit vectors make them 1.2-1.4x faster (`mcwave
bench`, section 2). The numbers are bitwise the same either way: without fast-math every
vector lane performs the scalar operations in the scalar order.

choose_vector_width() must run before numba is imported, which is why mcwave/__init__.py
calls it (this module imports nothing that imports numba). NUMBA_CPU_NAME or
NUMBA_CPU_FEATURES set by the user, or MCWAVE_VECTOR_BITS=256, leave numba's choice alone;
so does a numba imported before mcwave (numba reads NUMBA_CPU_FEATURES once, when its
codegen starts: setting it later would only mislead), and then os.environ is not touched.
The outcome is the result files' `vector_width` attribute.
"""
import math
import os
import sys

from .errors import SceneError, shorten

MEMORY_LIMIT = "MCWAVE_MEMORY_LIMIT"
VECTOR_BITS = "MCWAVE_VECTOR_BITS"
INJECT_FAULT = "MCWAVE_INJECT_FAULT"
PROGRESS_EVERY = "MCWAVE_PROGRESS_EVERY"
PROGRESS_EVERY_DEFAULT = 60.0
FAULTS = ("raise", "exit", "signal")
NUMBA_CPU = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES")

fault_hook = None          # callable(where), called by plan.inject_fault; None in real runs
_vector_width = "not chosen (choose_vector_width did not run)"


def _value(name):
    """The variable's value, or None when it is unset or empty."""
    value = os.environ.get(name)
    return value if value else None


def _refuse(name, value, expected):
    raise SceneError(f"{name}: expected {expected}, got {shorten(repr(value))}")


def _positive(name, expected):
    """The variable as a positive finite float, or None when not set."""
    value = _value(name)
    if value is None:
        return None
    try:
        number = float(value.strip())
    except ValueError:
        _refuse(name, value, expected)
    if not (math.isfinite(number) and number > 0):
        _refuse(name, value, expected)
    return number


def memory_limit():
    """MCWAVE_MEMORY_LIMIT in bytes, or None when not set."""
    return _positive(MEMORY_LIMIT, "a positive number of bytes (e.g. 8e9 or 8589934592, no unit)")


def progress_every():
    """MCWAVE_PROGRESS_EVERY in seconds: how often a progress line is written where stderr is
    not a terminal (PROGRESS_EVERY_DEFAULT when not set)."""
    every = _positive(PROGRESS_EVERY, "a positive number of seconds (e.g. 60, no unit)")
    return PROGRESS_EVERY_DEFAULT if every is None else every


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
    """Validate every variable mcwave reads; install (or remove) the fault hook that
    MCWAVE_INJECT_FAULT asks for. A hook installed in-process (install_fault_hook) stays
    while the variable is unset."""
    global fault_hook
    memory_limit()
    vector_bits()
    progress_every()
    spec = inject_fault()
    if spec is not None:
        fault_hook = EnvironmentFault(*spec)
    elif isinstance(fault_hook, EnvironmentFault):
        fault_hook = None


# ------------------------------------------------------------------ fault injection

class EnvironmentFault:
    """The hook MCWAVE_INJECT_FAULT = "HOW:AT" installs: at `where` == AT, "raise" raises
    RuntimeError, "exit" kills this process without a word (exit 17), "signal" sends it a
    SIGTERM (root, as it starts the final write, for "signal:final")."""

    def __init__(self, how, at):
        self.how, self.at = how, at

    def __repr__(self):
        return f"{self.how}:{self.at}"

    def __call__(self, where):
        if str(where) != self.at:
            return
        if self.how == "signal":
            import signal

            os.kill(os.getpid(), signal.SIGTERM)
        elif self.how == "exit":
            os._exit(17)
        else:
            raise RuntimeError(f"injected fault in block {where}")


def install_fault_hook(hook):
    """Install `hook(where)` (None: none), called at every block id and at "final";
    returns the previous hook."""
    global fault_hook
    previous, fault_hook = fault_hook, hook
    return previous


# ------------------------------------------------------------------ vector width

def _full_width_features():
    """The host's features without prefer-256-bit, on AVX-512 hosts; else None."""
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # noqa: BLE001 - no llvmlite or an unusual host: keep numba's default
        return None
    if "+avx512f" not in features.split(","):
        return None
    features = ",".join(f for f in features.split(",") if f.lstrip("+-") != "prefer-256-bit")
    return features + ",-prefer-256-bit"


def choose_vector_width():
    """Set NUMBA_CPU_FEATURES to the host's features without prefer-256-bit, on AVX-512
    hosts, unless the user decided otherwise or numba is already imported. Records the
    outcome (provenance()'s vector_width); returns the features set, or None."""
    global _vector_width
    user = [k for k in NUMBA_CPU if k in os.environ]
    if user:
        inherited = user == ["NUMBA_CPU_FEATURES"] and os.environ["NUMBA_CPU_FEATURES"] == _full_width_features()
        _vector_width = ("512 (NUMBA_CPU_FEATURES as mcwave sets it, inherited)" if inherited
                         else f"numba default (user set {' and '.join(user)})")
        return None
    if os.environ.get(VECTOR_BITS, "").strip() == "256":
        _vector_width = "256 (MCWAVE_VECTOR_BITS=256)"
        return None
    features = _full_width_features()
    if features is None:
        _vector_width = "numba default (no AVX-512)"
        return None
    if "numba" in sys.modules:
        _vector_width = "numba default (numba imported before mcwave: not applied)"
        return None
    os.environ["NUMBA_CPU_FEATURES"] = features
    _vector_width = "512 (NUMBA_CPU_FEATURES set by mcwave)"
    return features


# ------------------------------------------------------------------ provenance

def provenance():
    """What the variables decided, as flat result-file attributes: vector_width,
    mcwave_memory_limit (the value as set, or "none") and mcwave_inject_fault (the
    installed hook, "none" in real runs)."""
    hook = fault_hook
    if hook is None:
        fault = "none"
    elif isinstance(hook, EnvironmentFault):
        fault = repr(hook)
    else:
        fault = f"in-process hook {getattr(hook, '__qualname__', type(hook).__name__)}"
    limit = _value(MEMORY_LIMIT)
    return {
        "vector_width": _vector_width,
        "mcwave_memory_limit": shorten(limit.strip()) if limit else "none",
        "mcwave_inject_fault": fault,
    }
