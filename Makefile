# cobot3d — two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-dev
BENCH_STAMP := $(VENV)/.installed-bench
OUT    ?= out

.PHONY: demo test test-compiled bench lint clean fast pure

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,plot,mujoco,sweep,numba,view,browser-test]'
	touch $@

$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,plot,mujoco,sweep,numba,view,browser-test,bench]'
	touch $@

## demo: set up, then reproduce the thesis's runs (writes $(OUT)/report.md)
demo: $(STAMP)
	$(VENV)/bin/cobot3d reproduce --all --out $(OUT)

## test: set up, then run the test suite
test: $(STAMP)
	$(PY) -m pytest

## test-compiled: the test suite against the compiled build (`make fast`'s modules, built
## into a copy under build/compiled; the working tree stays as it is). Needs a C compiler.
COMPILED := build/compiled
test-compiled: $(STAMP)
	rm -rf $(COMPILED)
	mkdir -p $(COMPILED)
	cp -r src pyproject.toml $(COMPILED)/
	find $(COMPILED) \( -name __pycache__ -o -name '*.so' -o -name _compiled.json \) -prune -exec rm -rf {} +
	$(PY) -m cobot3d._build --target $(COMPILED)/src
	COBOT3D_TEST_BUILD=compiled PYTHONPATH="$(CURDIR)/$(COMPILED)/src" $(PY) -m pytest -p no:cacheprovider

## bench: benchmarks, side by side with the reference implementations (Pinocchio)
bench: $(BENCH_STAMP)
	$(PY) benchmarks/run.py
	$(PY) benchmarks/physics.py
	$(PY) benchmarks/sweep.py
	$(PY) benchmarks/viewer.py

## lint: ruff (lint + format check) and mypy strict on the package
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/mypy

## fast: the optional compiled build — the per-period modules compiled with mypyc, in
## place (docs/speed.md); `make pure` removes it. Needs a C compiler.
fast: $(STAMP)
	$(PY) -m cobot3d._build

pure: $(STAMP)
	$(PY) -m cobot3d._build clean

clean:
	find src -name '*.so' -delete
	rm -f src/cobot3d/_compiled.json
	rm -rf $(VENV) $(OUT) $(COMPILED) .pytest_cache .mypy_cache .ruff_cache .hypothesis
