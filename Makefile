# Two commands on a fresh machine: `make run` (the main job) and `make test` (the whole suite).
# Both create .venv the first time, with the versions the suite passed with (constraints.txt);
# `make test VENV=.venv-latest CONSTRAINTS=` tests a fresh resolve of pyproject.toml's bounds.
VENV ?= .venv
PYTHON ?= python3
CONSTRAINTS ?= -c constraints.txt
BIN := $(VENV)/bin

.PHONY: run test test-fast bench notebooks notebook-outputs mvtb-venv clean

$(BIN)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet $(CONSTRAINTS) -e '.[test]'
	$(BIN)/python -m diagrams.precompile  # numba's kernels into its cache: a first run loads them
	# The project's bytecode, as pip writes an installed package's: every process then starts
	# 0.5 s sooner where Python writes none itself (PYTHONDONTWRITEBYTECODE, read-only trees).
	$(BIN)/python -m compileall -q ibvs cameras diagrams >/dev/null
	touch $@

run: $(BIN)/.installed
	$(BIN)/ibvs-sim $(ARGS)

# The suite on every core (pytest-xdist; a core that is done takes tests from the other's queue,
# so the long tests at the end do not leave it idle); `make test PARALLEL=` runs it in one process.
PARALLEL ?= -n auto --dist worksteal

test: $(BIN)/.installed  # ends with the 30 slowest tests: where the suite's time goes
	$(BIN)/python -m pytest $(PARALLEL) --durations=30 $(PYTEST_ARGS)

test-fast: $(BIN)/.installed  # the suite without the long closed-loop runs (marked slow)
	$(BIN)/python -m pytest -m "not slow" $(PARALLEL) $(PYTEST_ARGS)

# JupyterLab on the notebooks (the `notebooks` extra, installed the first time).
$(BIN)/.notebooks: $(BIN)/.installed
	$(BIN)/pip install --quiet $(CONSTRAINTS) -e '.[test,notebooks]'
	touch $@

notebooks: $(BIN)/.notebooks
	$(BIN)/jupyter lab notebooks/

notebook-outputs: $(BIN)/.notebooks  # executes every notebook and stores it with its outputs
	cd notebooks && ../$(BIN)/jupyter nbconvert --to notebook --execute --inplace \
	    --ExecutePreprocessor.timeout=600 *.ipynb

bench: $(BIN)/.installed mvtb-venv  # every benchmark, one JSON file under results/
	$(BIN)/python benchmarks/run_all.py

# Corke's Machine Vision Toolbox in a virtual environment of its own (it needs opencv-python,
# which clashes with our opencv-python-headless), for bench_ibvs_law.py's comparison.
mvtb-venv: .venv-mvtb/bin/python
.venv-mvtb/bin/python:
	@echo "Installing Corke's Machine Vision Toolbox into .venv-mvtb (about 1 GB, once), for bench_ibvs_law.py's comparison"
	$(PYTHON) -m venv .venv-mvtb
	.venv-mvtb/bin/pip install --quiet machinevision-toolbox-python==2.4.1

clean:  # the virtual environments and every run's results
	@echo "removing $(VENV) .venv-latest .venv-mvtb results/"
	rm -rf $(VENV) .venv-latest .venv-mvtb results
