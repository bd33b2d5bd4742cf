# fullcar-mj: `make demo` runs the main job, `make test` the tests; both set up .venv first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: setup chromium demo test test-slow test-all figures bench reproduce reproduce-paper reports clean

# (re)install when the package definition or the compiled callback changes
$(STAMP): pyproject.toml setup.py fullcar_mj/engine/csrc/passive.c
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $@

setup: $(STAMP)

# Debian's chromium, which tests/test_viewer_browser.py drives through playwright (no browser
# download): installed with apt-get when missing and make runs as root; otherwise the test fails
# saying what to install
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium; \
	  else \
	    echo "chromium is missing and make is not root: tests/test_viewer_browser.py will fail (apt-get install chromium)" >&2; \
	  fi; }

demo: $(STAMP)
	$(BIN)/python -m fullcar_mj.bifurcate

test: $(STAMP) chromium
	$(BIN)/python -m pytest

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

test-all: $(STAMP) chromium
	$(BIN)/python -m pytest -m "slow or not slow"

# the README's viewer screenshot (docs/figures/viewer.png), from the browser test
figures: $(STAMP) chromium
	FULLCAR_UPDATE_FIGURES=1 $(BIN)/python -m pytest -q tests/test_viewer_browser.py

# every figure of the paper and REPORT.md in results/ (quick: minutes; paper: the paper's protocol)
reproduce: $(STAMP)
	$(BIN)/python -m fullcar_mj.reproduce --fidelity quick --out results/report

reproduce-paper: $(STAMP)
	$(BIN)/python -m fullcar_mj.reproduce --fidelity paper --out results/report-paper

# the committed reports (report/ and report/paper/), regenerated on purpose
reports: $(STAMP)
	$(BIN)/python -m fullcar_mj.reproduce --fidelity quick --out report
	$(BIN)/python -m fullcar_mj.reproduce --fidelity paper --out report/paper

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_core.py

clean:
	rm -rf $(VENV) build *.egg-info fullcar_mj/engine/_passive*.so
