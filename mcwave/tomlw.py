"""Scene TOML from dictionaries, so that tools derive scenes from scenes and validate them
like files: `derive(text, {"ensemble.realisations": 512, ...})` is the one way they do it.
The writing is tomli-w's (any string, multi-line or not ASCII, any key)."""
import tomllib

import tomli_w


def dumps(d, header=""):
    """TOML text of a scene dict, after `header` as comment lines."""
    lines = "".join(f"# {line}\n" for line in header.splitlines())
    return lines + tomli_w.dumps(d)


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
