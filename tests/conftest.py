"""Shared helpers: scene text builders, in-process and mpirun runs, result comparison."""
import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

BIN = os.path.dirname(sys.executable)
MPIRUN = os.path.join(BIN, "mpirun")


def scene_text(model, lattice="width = 128\ndepth = 40", load="point = 1.0",
               observables="response = true", ensemble="realisations = 64\nblock = 16\nseed = 5",
               output="out.h5", extra=""):
    """A scene TOML text from its tables' bodies."""
    return textwrap.dedent(f"""\
        {extra}
        [model]
        {model}
        [lattice]
        {lattice}
        [load]
        {load}
        [observables]
        {observables}
        [ensemble]
        {ensemble}
        [output]
        path = "{output}"
        """)


@pytest.fixture
def write_scene(tmp_path):
    """write_scene(text, name='scene.toml') -> path of the scene file in tmp_path."""
    def _write(text, name="scene.toml"):
        p = tmp_path / name
        p.write_text(text)
        return str(p)
    return _write


def mcwave(args, cwd, np_=None, timeout=120, env=None):
    """Run the mcwave CLI in a subprocess (under mpirun -n np_ if given; `env` replaces the
    environment when given)."""
    cmd = [os.path.join(BIN, "mcwave")] + list(args)
    if np_ is not None:
        cmd = [MPIRUN, "-n", str(np_)] + cmd
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def run_in_process(scene):
    """Run a Scene on this process's MPI.COMM_WORLD; returns (plan, result, sections)."""
    from mpi4py import MPI

    from mcwave.plan import prepare
    from mcwave.runner import run_scene

    return run_scene(prepare(scene), MPI.COMM_WORLD, force=True)


def datasets(path, skip=()):
    """{name: array} of every dataset in a result file."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not any(name.startswith(s) for s in skip):
                out[name] = obj[()]
        f.visititems(visit)
    return out


def assert_files_identical(a, b, skip=()):
    """Every dataset of two result files bitwise equal (NaNs in the same places)."""
    da, db = datasets(a, skip), datasets(b, skip)
    assert sorted(da) == sorted(db)
    for k in da:
        x, y = da[k], db[k]
        if isinstance(x, (np.ndarray, np.floating)) and x.dtype.kind == "f":     # a scalar dataset: np.float64
            assert np.array_equal(x, y, equal_nan=True), k
        elif isinstance(x, np.ndarray) and x.dtype.names:
            for field in x.dtype.names:
                xf, yf = x[field], y[field]
                if xf.dtype.kind == "f":
                    assert np.array_equal(xf, yf, equal_nan=True), (k, field)
                else:
                    assert (xf == yf).all(), (k, field)
        else:
            assert np.array_equal(x, y), k
