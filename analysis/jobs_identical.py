"""Do the shipped jobs give the same bits? For refactors that must change no number.

    python analysis/jobs_identical.py run DIR        # every jobs/*.toml and jobs/checks/*.toml -> DIR
    python analysis/jobs_identical.py compare A B    # every dataset of A/x.h5 bitwise equal to B/x.h5

Run it before a refactor (`run before`), after it (`run after`), then `compare before after`:
exit 0 when every dataset of every file is identical (NaNs in the same places), 1 with the
first differences otherwise. Attributes (timings, provenance, the code's fingerprint) are
not compared; the scene text is, so both runs must use the same job files.
"""
import glob
import os
import subprocess
import sys

import h5py
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.dirname(sys.executable)


def jobs():
    return sorted(glob.glob(os.path.join(ROOT, "jobs", "*.toml"))
                  + glob.glob(os.path.join(ROOT, "jobs", "checks", "*.toml")))


def run(out, ranks=2):
    """Run every job with its output redirected into `out` (one file per job)."""
    os.makedirs(out, exist_ok=True)
    for path in jobs():
        name = os.path.relpath(path, os.path.join(ROOT, "jobs")).replace(os.sep, "_")[:-5]
        with open(path) as f:
            text = f.read()
        scene = os.path.join(out, name + ".toml")
        # the output path is the only line changed, so the scene texts of two runs agree
        lines = [line for line in text.splitlines() if not line.strip().startswith("path")]
        body = "\n".join(lines).replace("[output]", "")
        with open(scene, "w") as f:
            f.write(body + f'\n[output]\npath = "{name}.h5"\n')
        cmd = [os.path.join(BIN, "mpirun"), "-n", str(ranks), os.path.join(BIN, "mcwave"), "run", "--quiet",
               "--force", os.path.basename(scene)]
        r = subprocess.run(cmd, cwd=out, capture_output=True, text=True)
        print(f"{name}: exit {r.returncode}" + (f" {r.stderr.strip().splitlines()[-1]}" if r.returncode else ""))
        if r.returncode:
            sys.exit(2)


def datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def same(x, y):
    if isinstance(x, np.ndarray) and x.dtype.names:
        return x.dtype == y.dtype and all(same(x[k], y[k]) for k in x.dtype.names)
    if isinstance(x, np.ndarray) and x.dtype.kind in "fc":
        return x.shape == y.shape and np.array_equal(x, y, equal_nan=True)
    return np.array_equal(x, y)


def compare(a, b):
    names = sorted(os.path.basename(p) for p in glob.glob(os.path.join(a, "*.h5")))
    bad = 0
    for name in names:
        pb = os.path.join(b, name)
        if not os.path.exists(pb):
            print(f"{name}: missing in {b}")
            bad += 1
            continue
        da, db = datasets(os.path.join(a, name)), datasets(pb)
        diff = sorted(set(da) ^ set(db)) + [k for k in sorted(set(da) & set(db)) if not same(da[k], db[k])]
        print(f"{name}: {'identical' if not diff else 'DIFFERENT: ' + ', '.join(diff[:8])} ({len(da)} datasets)")
        bad += bool(diff)
    print(f"{len(names) - bad} of {len(names)} files identical")
    return 1 if bad or not names else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "run":
        run(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    else:
        sys.exit(__doc__)
