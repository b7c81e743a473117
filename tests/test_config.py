"""mcwave.config: every MCWAVE_* variable validated like a scene key (one line naming it),
the vector-width choice and what it decided in every result file's provenance, and fault
injection behind a hook (no environment lookup per block)."""
import json
import os
import subprocess
import sys

import pytest
from conftest import run_in_process, scene_text
from test_bad_input import GOOD, listing, refused, run_cli

from mcwave import config
from mcwave.errors import SceneError
from mcwave.plan import inject_fault
from mcwave.scene import parse_scene
from mcwave.store import open_result

QMODEL = 'kind = "qmodel"\nq = {dist = "uniform", lo = 0.1, hi = 0.9}'
VECTOR_WIDTHS = ("512 (NUMBA_CPU_FEATURES set by mcwave)", "256 (MCWAVE_VECTOR_BITS=256)",
                 "512 (NUMBA_CPU_FEATURES as mcwave sets it, inherited)",
                 "numba default (numba imported before mcwave: not applied)", "numba default (no AVX-512)")


@pytest.fixture
def no_hook(monkeypatch):
    """No fault hook and no MCWAVE_* variable; both restored afterwards."""
    for name in (config.MEMORY_LIMIT, config.VECTOR_BITS, config.INJECT_FAULT, config.PROGRESS_EVERY):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(config, "fault_hook", None)


# ------------------------------------------------------------------ validation

@pytest.mark.parametrize("name, value, expect", [
    ("MCWAVE_MEMORY_LIMIT", "abc", "MCWAVE_MEMORY_LIMIT: expected a positive number of bytes"),
    ("MCWAVE_MEMORY_LIMIT", "1GiB", "got '1GiB'"),
    ("MCWAVE_MEMORY_LIMIT", " ", "got ' '"),
    ("MCWAVE_MEMORY_LIMIT", "inf", "got 'inf'"),
    ("MCWAVE_MEMORY_LIMIT", "nan", "got 'nan'"),        # used to switch the memory check off
    ("MCWAVE_MEMORY_LIMIT", "-1e9", "got '-1e9'"),
    ("MCWAVE_MEMORY_LIMIT", "1e3", "ensemble: the run needs about"),   # a valid limit is used
    ("MCWAVE_VECTOR_BITS", "128", "MCWAVE_VECTOR_BITS: expected 256"),
    ("MCWAVE_INJECT_FAULT", "raise:x", "MCWAVE_INJECT_FAULT: expected HOW:WHERE"),
    ("MCWAVE_PROGRESS_EVERY", "1m", "MCWAVE_PROGRESS_EVERY: expected a positive number of seconds"),
])
def test_bad_environment_variable_gets_one_line(name, value, expect, tmp_path, monkeypatch, capsys, no_hook):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(name, value)
    (tmp_path / "g.toml").write_text(GOOD)
    refused(*run_cli(["run", "g.toml"], capsys), expect)
    assert listing(tmp_path) == ["g.toml"]


@pytest.mark.parametrize("name, value, message", [
    ("MCWAVE_MEMORY_LIMIT", "8 GB",
     "MCWAVE_MEMORY_LIMIT: expected a positive number of bytes (e.g. 8e9 or 8589934592, no unit), got '8 GB'"),
    ("MCWAVE_VECTOR_BITS", "512",
     "MCWAVE_VECTOR_BITS: expected 256 (keep 256-bit vectors) or unset (the full width), got '512'"),
    ("MCWAVE_INJECT_FAULT", "crash:3",
     'MCWAVE_INJECT_FAULT: expected HOW:WHERE with HOW one of raise, exit, signal and WHERE a block id or '
     '"final", got \'crash:3\''),
    ("MCWAVE_PROGRESS_EVERY", "0", "MCWAVE_PROGRESS_EVERY: expected a positive number of seconds (e.g. 60, no unit), "
     "got '0'"),
])
def test_check_names_the_variable(name, value, message, monkeypatch, no_hook):
    monkeypatch.setenv(name, value)
    with pytest.raises(SceneError) as e:
        config.check()
    assert str(e.value) == message
    assert config.fault_hook is None


def test_valid_and_unset_values(monkeypatch, no_hook):
    config.check()
    assert config.memory_limit() is None and config.vector_bits() is None and config.inject_fault() is None
    assert config.progress_every() == config.PROGRESS_EVERY_DEFAULT == 60
    monkeypatch.setenv("MCWAVE_PROGRESS_EVERY", "0.5")
    assert config.progress_every() == 0.5
    monkeypatch.setenv("MCWAVE_MEMORY_LIMIT", " 8e9 ")
    monkeypatch.setenv("MCWAVE_VECTOR_BITS", "256")
    monkeypatch.setenv("MCWAVE_INJECT_FAULT", "exit:12")
    assert config.memory_limit() == 8e9 and config.vector_bits() == 256
    assert config.inject_fault() == ("exit", "12")
    for name in ("MCWAVE_MEMORY_LIMIT", "MCWAVE_VECTOR_BITS", "MCWAVE_INJECT_FAULT", "MCWAVE_PROGRESS_EVERY"):
        monkeypatch.setenv(name, "")       # empty: as unset
    config.check()
    assert config.memory_limit() is None and config.fault_hook is None and config.progress_every() == 60


# ------------------------------------------------------------------ the fault hook

def test_inject_fault_does_nothing_without_a_hook(monkeypatch, no_hook):
    """The variable alone does nothing: it is read when a Plan is made (config.check), not
    per block; check() installs its hook, and takes it away once the variable is unset."""
    monkeypatch.setenv("MCWAVE_INJECT_FAULT", "raise:3")
    inject_fault(3)
    inject_fault("final")
    config.check()
    assert repr(config.fault_hook) == "raise:3"
    inject_fault(2)
    inject_fault("final")
    with pytest.raises(RuntimeError, match=r"^injected fault in block 3$"):
        inject_fault(3)
    monkeypatch.delenv("MCWAVE_INJECT_FAULT")
    config.check()
    assert config.fault_hook is None
    inject_fault(3)


def test_an_installed_hook_is_called_at_every_block_and_the_final_write(tmp_path, no_hook):
    calls = []

    def record(where):
        calls.append(where)

    assert config.install_fault_hook(record) is None
    config.check()                  # no MCWAVE_INJECT_FAULT: an in-process hook stays
    assert config.fault_hook is record
    inject_fault(7)
    assert calls == [7]
    calls.clear()
    s = parse_scene(scene_text(QMODEL, lattice="width = 64\ndepth = 10",
                               ensemble="realisations = 32\nblock = 8\nseed = 1", output=str(tmp_path / "h.h5")))
    run_in_process(s)
    assert sorted(calls[:-1]) == [0, 1, 2, 3] and calls[-1] == "final"
    with open_result(s.output) as f:
        assert f.attrs["mcwave_inject_fault"] == "in-process hook " + record.__qualname__
    assert config.install_fault_hook(None) is record


# ------------------------------------------------------------------ provenance

def test_result_file_records_the_variables(tmp_path, monkeypatch, no_hook):
    s = parse_scene(scene_text(QMODEL, lattice="width = 64\ndepth = 10",
                               ensemble="realisations = 16\nblock = 8\nseed = 2", output=str(tmp_path / "a.h5")))
    run_in_process(s)
    with open_result(s.output) as f:
        a = dict(f.attrs)
    assert a["mcwave_memory_limit"] == "none" and a["mcwave_inject_fault"] == "none"
    assert a["vector_width"] in VECTOR_WIDTHS or a["vector_width"].startswith("numba default (user set NUMBA_CPU")
    assert a["vector_width"] == config.provenance()["vector_width"]

    monkeypatch.setenv("MCWAVE_MEMORY_LIMIT", "8e9")
    s = s.replace(output=str(tmp_path / "b.h5"))
    run_in_process(s)
    with open_result(s.output) as f:
        assert f.attrs["mcwave_memory_limit"] == "8e9" and f.attrs["mcwave_inject_fault"] == "none"


# ------------------------------------------------------------------ the vector width, in fresh processes

PROBE = r"""
import json, os, sys
features, first = sys.argv[1], sys.argv[2] == "numba-first"
if first:
    import numba
import llvmlite.binding as llvm
class _Features:
    def flatten(self):
        return features
llvm.get_host_cpu_features = lambda: _Features()     # a host with exactly these features
before = dict(os.environ)
import mcwave.config as config
print(json.dumps({"vector_width": config.provenance()["vector_width"],
                  "features": os.environ.get("NUMBA_CPU_FEATURES"), "environ_changed": dict(os.environ) != before,
                  "numba_loaded": "numba" in sys.modules}))
"""
AVX512 = "+avx2,+avx512f,+prefer-256-bit,+sse4.2"
FULL = "+avx2,+avx512f,+sse4.2,-prefer-256-bit"


def probe(features, first=False, **env):
    clean = {k: v for k, v in os.environ.items()
             if k not in ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "MCWAVE_VECTOR_BITS")}
    r = subprocess.run([sys.executable, "-c", PROBE, features, "numba-first" if first else "mcwave-first"],
                       env=dict(clean, **env), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_full_width_on_avx512_set_before_numba():
    got = probe(AVX512)
    assert got == {"vector_width": "512 (NUMBA_CPU_FEATURES set by mcwave)", "features": FULL,
                   "environ_changed": True, "numba_loaded": False}


def test_numba_imported_first_is_recorded_and_leaves_the_environment_alone():
    got = probe(AVX512, first=True)
    assert got == {"vector_width": "numba default (numba imported before mcwave: not applied)", "features": None,
                   "environ_changed": False, "numba_loaded": True}


@pytest.mark.parametrize("features, env, width", [
    ("+avx2,+sse4.2", {}, "numba default (no AVX-512)"),
    (AVX512, {"MCWAVE_VECTOR_BITS": "256"}, "256 (MCWAVE_VECTOR_BITS=256)"),
    (AVX512, {"NUMBA_CPU_FEATURES": "+avx2"}, "numba default (user set NUMBA_CPU_FEATURES)"),
    (AVX512, {"NUMBA_CPU_NAME": "generic"}, "numba default (user set NUMBA_CPU_NAME)"),
    (AVX512, {"NUMBA_CPU_FEATURES": FULL}, "512 (NUMBA_CPU_FEATURES as mcwave sets it, inherited)"),
])
def test_the_choices_that_leave_numba_alone(features, env, width):
    got = probe(features, **env)
    assert got == {"vector_width": width, "features": env.get("NUMBA_CPU_FEATURES"), "environ_changed": False,
                   "numba_loaded": False}
