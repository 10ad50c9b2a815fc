# cobot3d — two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-dev
BENCH_STAMP := $(VENV)/.installed-bench
OUT    ?= out

.PHONY: demo test test-pure test-compiled bench lint clean fast pure

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,plot,mujoco,sweep,numba,view,browser-test]'
	touch $@

$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,plot,mujoco,sweep,numba,view,browser-test,bench]'
	touch $@

## demo: set up (with the compiled build when a C compiler is there), then reproduce the
## thesis's runs (writes $(OUT)/report.md)
demo: $(STAMP)
	$(PY) -m cobot3d._build ensure
	$(VENV)/bin/cobot3d reproduce --all --out $(OUT)

## test: set up (with the compiled build when a C compiler is there), then run the tests
test: $(STAMP)
	$(PY) -m cobot3d._build ensure
	$(PY) -m pytest

## test-pure: the test suite against pure Python (COBOT3D_PURE=1: the compiled modules,
## if built, are not imported)
test-pure: $(STAMP)
	COBOT3D_PURE=1 COBOT3D_TEST_BUILD=pure $(PY) -m pytest

## test-compiled: the test suite against the compiled build, which must be there
test-compiled: $(STAMP)
	$(PY) -m cobot3d._build ensure --strict
	COBOT3D_TEST_BUILD=compiled $(PY) -m pytest

## bench: benchmarks, side by side with the reference implementations (Pinocchio)
bench: $(BENCH_STAMP)
	$(PY) -m cobot3d._build ensure
	$(PY) benchmarks/run.py
	$(PY) benchmarks/physics.py
	$(PY) benchmarks/sweep.py
	$(PY) benchmarks/viewer.py

## lint: ruff (lint + format check) and mypy strict on the package
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/mypy

## fast: the compiled build — the per-period modules compiled with mypyc, in place
## (docs/speed.md; `make demo` and `make test` build it when missing or stale); `make
## pure` removes it. Needs a C compiler.
fast: $(STAMP)
	$(PY) -m cobot3d._build

pure: $(STAMP)
	$(PY) -m cobot3d._build clean

clean:
	find src -name '*.so' -delete
	rm -f src/cobot3d/_compiled.json
	rm -rf $(VENV) $(OUT) build .pytest_cache .mypy_cache .ruff_cache .hypothesis
