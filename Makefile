# The verbs a user types. Everything installs into .venv from pyproject.toml,
# MPI included (the mpich wheel provides mpirun).
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed
MIN_VENV  ?= .venv-min
MIN_BIN    = $(MIN_VENV)/bin
MIN_STAMP  = $(MIN_VENV)/.installed
PDE_VENV  ?= .venv-pde
PDE_STAMP  = $(PDE_VENV)/.installed
PDE_VERSION ?= 0.59.0
NP     ?= 2

.PHONY: install run test test-min lint test-slow test-all bench bench-pde check check-full coverage cost figures clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,analysis]'
	touch $(STAMP)

install: $(STAMP)

# The default job: the built-in default scene on $(NP) ranks (overwrites its result file).
run: $(STAMP)
	$(BIN)/mpirun -n $(NP) $(BIN)/mcwave run --force

# The default test suite (what CI runs): everything not marked slow.
test: $(STAMP)
	$(BIN)/python -m pytest

# The same tests against the oldest versions pyproject.toml allows (constraints-min.txt, the build
# backend's included), in $(MIN_VENV). mpi4py 3.1 has no wheel: it compiles with the mpich wheel's
# mpicc, so mpich goes in first, and never from pip's cache (a wheel built for another venv links
# that venv's libmpi). Its own numba cache, so neither venv recompiles the other's kernels.
$(MIN_STAMP): pyproject.toml constraints-min.txt
	$(PYTHON) -m venv $(MIN_VENV)
	$(MIN_BIN)/python -m pip install --quiet --upgrade pip
	$(MIN_BIN)/python -m pip install --quiet -c constraints-min.txt mpich
	MPICC=$(abspath $(MIN_BIN))/mpicc $(MIN_BIN)/python -m pip install --quiet --no-cache-dir \
		-c constraints-min.txt --build-constraint constraints-min.txt mpi4py
	$(MIN_BIN)/python -m pip install --quiet -c constraints-min.txt --build-constraint constraints-min.txt \
		-e '.[test,analysis]'
	touch $(MIN_STAMP)

test-min: $(MIN_STAMP)
	NUMBA_CACHE_DIR=$(abspath $(MIN_VENV))/numba-cache $(MIN_BIN)/python -m pytest

# ruff with the rules in pyproject.toml (also a test: tests/test_lint.py)
lint: $(STAMP)
	$(BIN)/python -m ruff check mcwave tests analysis

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

test-all: $(STAMP)
	$(BIN)/python -m pytest -m "slow or not slow"

# Throughput of every kernel against plain numpy, 1 and 2 ranks (prints the table); against
# py-pde too once `make bench-pde` has built its environment.
bench: $(STAMP)
	$(BIN)/mcwave bench

# py-pde (WavePDE, the bench's off-the-shelf baseline) in an environment of its own, $(PDE_VENV):
# its numba and numpy are not mcwave's, and mcwave never imports it (the bench runs
# mcwave/bench/pde_wave.py with $(PDE_VENV)/bin/python).
$(PDE_STAMP):
	$(PYTHON) -m venv $(PDE_VENV)
	$(PDE_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(PDE_VENV)/bin/python -m pip install --quiet "py-pde==$(PDE_VERSION)"
	touch $(PDE_STAMP)

bench-pde: $(PDE_STAMP)

# Simulation against theory (overwrites its check file; CHECK_ARGS adds options, e.g. --only cR_frozen).
# The quick suite (~30 s on 2 cores) -> results/check.h5:
check: $(STAMP)
	$(BIN)/mpirun -n $(NP) $(BIN)/mcwave check --quick --force $(CHECK_ARGS)

# The full suite (16x the realisations, more sweep points; ~8 minutes on 2 cores) -> results/check-full.h5:
check-full: $(STAMP)
	$(BIN)/mpirun -n $(NP) $(BIN)/mcwave check --force --output results/check-full.h5 $(CHECK_ARGS)

# Error bars against the scatter over 64 seeds, every headline estimate (~5 min) -> results/coverage.h5:
coverage: $(STAMP)
	$(BIN)/mpirun -n $(NP) $(BIN)/mcwave check --coverage --force $(CHECK_ARGS)

# What accuracy costs for one scene: make cost SCENE=jobs/wave_frozen.toml
SCENE ?= jobs/default.toml
cost: $(STAMP)
	$(BIN)/mpirun -n $(NP) $(BIN)/mcwave cost --force $(SCENE)
	$(BIN)/mcwave plot results/cost-$(basename $(notdir $(SCENE))).h5

# The README's figures (docs/figures/): the default job's peaks, a sweep's c_R against eps, and
# the pile profiles of wedges and cones with their yield functions, and BCC against the IFE
# limit states (the seed's figure "bounds").
PILES = results/pile_fpa.h5 results/pile_cone_fpa.h5 results/pile_bcc.h5 results/pile_cone_bcc.h5
figures: $(STAMP)
	$(BIN)/mpirun -n $(NP) $(BIN)/mcwave run --force --quiet jobs/default.toml jobs/sweep_wave_cR.toml
	$(BIN)/mcwave plot results/default.h5 results/sweep_wave_cR.h5 -o results/figures
	$(BIN)/mpirun -n $(NP) $(BIN)/mcwave run --force --quiet jobs/pile_fpa.toml jobs/pile_cone_fpa.toml \
		jobs/pile_bcc.toml jobs/pile_cone_bcc.toml
	mkdir -p docs/figures
	$(BIN)/python analysis/plot_pile.py $(PILES) --yield -o docs/figures/pile-cone-wedge.png
	$(BIN)/python analysis/plot_pile.py results/pile_bcc.h5 --bounds -o docs/figures/pile-ife-bounds.png
	cp results/figures/default-peaks.png results/figures/sweep_wave_cR-sweep.png docs/figures/

clean:
	rm -rf $(VENV) $(MIN_VENV) $(PDE_VENV) results build *.egg-info .pytest_cache .hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
