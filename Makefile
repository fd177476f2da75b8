# Two commands do everything on a fresh machine: `make figures` and `make test`.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.deburr-lab-installed
export MPLBACKEND := Agg
export PYVISTA_OFF_SCREEN := true
# test processes (pytest-xdist): the suite is CPU-bound and this machine has 2 cores;
# --dist loadgroup keeps the tests of one `pytest.mark.xdist_group` (an expensive module fixture)
# on one worker, so the fixture is built once, not once per worker
JOBS ?= 2

.PHONY: figures baselines test test-fast notebooks bench lab clean-venv

$(STAMP): environment.txt pyproject.toml scripts/bootstrap.sh
	bash scripts/bootstrap.sh
	touch $(STAMP)

# Every figure at print size into figures/, and the gallery page figures/index.html.
figures: $(STAMP)
	$(PY) -m deburr_lab.figures --out figures

# Approve figure changes: redraw the image tests' baselines (tests/baseline/, 50 dpi), then look
# at `git status tests/baseline` and commit what was meant (docs/figures.md). NAMES=... for some.
baselines: $(STAMP)
	$(PY) -m deburr_lab.figures --baselines $(NAMES)

# The whole suite: unit tests, the package's numpydoc examples (doctests), then every notebook
# executed off screen (nbmake), as a user runs them (their figures go to a scratch folder,
# paths.figures_dir()); then check that the notebooks left every tracked file as it was.
test: $(STAMP) notebooks
	$(PY) -m pytest -n $(JOBS) --dist loadgroup tests
	$(PY) -m pytest --doctest-modules deburr_lab -p no:cacheprovider
	env -u DEBURR_LAB_FIGURES $(PY) -m pytest -p no:cacheprovider -p no:dash --nbmake --nbmake-timeout=600 -n $(JOBS) notebooks/*.ipynb -o "filterwarnings=" -o "addopts="
	@if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then \
		git diff --quiet -- figures data notebooks || { echo "make test: the notebooks changed tracked files:"; git diff --stat -- figures data notebooks; exit 1; }; \
	fi

# Unit tests without the long statistical runs (marker `slow`), for quick iteration.
test-fast: $(STAMP)
	$(PY) -m pytest -n $(JOBS) --dist loadgroup tests -m "not slow"

notebooks: $(STAMP)
	$(PY) -m jupytext --quiet --to ipynb notebooks/[0-9]*.py

bench: $(STAMP)
	$(PY) benchmarks/bench_ransac.py
	$(PY) benchmarks/bench_cad.py
	$(PY) benchmarks/bench_sweep.py
	$(PY) benchmarks/bench_robot.py
	$(PY) benchmarks/bench_batch.py

lab: $(STAMP) notebooks
	$(VENV)/bin/jupyter lab notebooks/

clean-venv:
	rm -rf $(VENV)
