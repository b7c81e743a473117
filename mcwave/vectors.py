"""Let numba use the CPU's full vector width.

On CPUs with AVX-512, LLVM prefers 256-bit vectors by default ("prefer-256-bit", a
guard against clock throttling on early AVX-512 parts). mcwave's kernels are long
streams of 64-bit integer hashing and float arithmetic over the contiguous realisation
axis, and 512-bit vectors make them 1.2-1.4x faster (`mcwave bench`, section 2).
The numbers are bitwise the same either way: without fast-math every vector lane
performs the scalar operations in the scalar order.

This must run before numba is imported, which is why mcwave/__init__.py calls it.
NUMBA_CPU_NAME or NUMBA_CPU_FEATURES set by the user, or MCWAVE_VECTOR_BITS=256, leave
numba's choice alone.
"""
import os


def prefer_full_width():
    """Set NUMBA_CPU_FEATURES to the host's features without prefer-256-bit, on
    AVX-512 hosts, unless the user decided otherwise. Returns the features set, or None."""
    if any(k in os.environ for k in ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES")):
        return None
    if os.environ.get("MCWAVE_VECTOR_BITS", "").strip() == "256":
        return None
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # noqa: BLE001 - no llvmlite or an unusual host: keep numba's default
        return None
    if "+avx512f" not in features.split(","):
        return None
    features = ",".join(f for f in features.split(",") if f.lstrip("+-") != "prefer-256-bit")
    os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"
    return os.environ["NUMBA_CPU_FEATURES"]
