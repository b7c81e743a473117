"""A minimal TOML writer for scene dictionaries (tables of scalars, lists and inline
tables), so that tools can derive scenes from scenes and validate them like files:
`derive(text, {"ensemble.realisations": 512, ...})` is the one way they do it."""
import math
import tomllib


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



def set_key(d, dotted, v):
    """Set d["a"]["b"] = v for dotted = "a.b" (tables made as needed); None removes the key."""
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    if v is None:
        d.pop(keys[-1], None)
    else:
        d[keys[-1]] = v


def derive(text_or_dict, changes=(), header=""):
    """Scene TOML text with dotted-key changes applied ({"model.noise.ell": 8, "run": None}):
    the scene text (or an already-read dict, which is not modified) read, changed, written."""
    d = tomllib.loads(text_or_dict) if isinstance(text_or_dict, str) else _copy(text_or_dict)
    for k, v in dict(changes).items():
        set_key(d, k, v)
    return dumps(d, header=header)


def _copy(d):
    return {k: _copy(v) if isinstance(v, dict) else v for k, v in d.items()}
