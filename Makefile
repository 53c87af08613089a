# The README's two commands live here: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test venv browser lint clean

# setup.py builds the compiled modules (the .pyx files): a change to one rebuilds them.
$(STAMP): pyproject.toml setup.py swarmctl/planner/ils.pyx policies/stage_kernel.pyx
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test,bench]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/swarmctl run missions/demo.yaml --out out/demo

# Debian's chromium for the browser test (Playwright cannot fetch its own builds here): as
# root on Debian it is installed, elsewhere tests/test_view_browser.py skips and says why.
browser:
	@command -v chromium >/dev/null || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      chromium >/dev/null || echo "apt-get could not install chromium: the browser test will skip"; \
	  else echo "no chromium, and not root on Debian: the browser test will skip"; fi; }

test: $(STAMP) browser
	$(BIN)/python -m pytest -q

# ruff, then mypy on swarmctl, vehicles_sim and policies (pyproject's [tool.mypy]).
lint: $(STAMP)
	$(BIN)/ruff check swarmctl vehicles_sim policies tests examples setup.py
	$(BIN)/mypy

clean:
	rm -rf out build *.egg-info .mypy_cache
