"""A minimal TOML writer for scene dictionaries (tables of scalars, lists and inline
tables), so that tools can derive scenes from scenes and validate them like files."""
import math


def value(v):
    """One TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def key(k):
    return k if k.replace("_", "").isalnum() else value(str(k))


def dumps(d, header=""):
    """TOML text of a dict whose values are scalars or (one level of) tables."""
    lines = [f"# {line}" for line in header.splitlines()]
    lines += [f"{key(k)} = {value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for name, body in d.items():
        if isinstance(body, dict):
            lines.append(f"\n[{key(name)}]")
            lines += [f"{key(k)} = {value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"
