# fullcar-mj: `make demo` runs the main job, `make test` the tests; both set up .venv first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: setup demo test test-slow test-all bench reproduce reproduce-paper clean

# (re)install when the package definition or the compiled callback changes
$(STAMP): pyproject.toml setup.py fullcar_mj/engine/csrc/passive.c
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $@

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m fullcar_mj.bifurcate

test: $(STAMP)
	$(BIN)/python -m pytest

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

test-all: $(STAMP)
	$(BIN)/python -m pytest -m "slow or not slow"

# every figure of the paper and report/REPORT.md (quick: minutes; paper: the paper's protocol, ~1.5 h)
reproduce: $(STAMP)
	$(BIN)/python -m fullcar_mj.reproduce --fidelity quick

reproduce-paper: $(STAMP)
	$(BIN)/python -m fullcar_mj.reproduce --fidelity paper --out report/paper

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_core.py

clean:
	rm -rf $(VENV) build *.egg-info fullcar_mj/engine/_passive*.so
