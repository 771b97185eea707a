# highfive: two commands on a fresh machine.
#   make test     set up .venv if missing, then ruff + pytest
#   make compare  set up .venv if missing, then the main comparison
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEBS := graphviz chromium
export MPLBACKEND := Agg

.PHONY: test compare venv debs lint clean figures diagrams bytecode

$(STAMP): pyproject.toml setup.py highfive/collision/_ckernels.c highfive/collision/_cregions.c highfive/planning/_cnear.c
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	$(PY) -m compileall -q highfive
	@touch $(STAMP)

# The package's bytecode, written even where PYTHONDONTWRITEBYTECODE is set (an editable
# install is not compiled by pip): without it every process compiles every module it
# imports again, which costs a one-shot `python -m highfive.plan` about 0.07 s. Only
# changed modules are rewritten.
bytecode: $(STAMP)
	@$(PY) -m compileall -q highfive

venv: $(STAMP)

# Debian packages the tests need (dot for the diagram SVG, chromium for the browser test).
debs:
	@missing=""; \
	command -v dot >/dev/null || missing="$$missing graphviz"; \
	command -v chromium >/dev/null || missing="$$missing chromium"; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; \
	fi

lint: $(STAMP)
	$(VENV)/bin/ruff check highfive tests

test: $(STAMP) debs lint
	$(PY) -m pytest -p no:cacheprovider

compare: $(STAMP) debs bytecode
	$(PY) -m highfive.experiments.compare --out experiments/results/latest

diagrams: $(STAMP) debs
	$(PY) -m highfive.systems.diagram --out diagrams/

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build highfive/collision/_ckernels.*.so highfive/collision/_cregions.*.so highfive/planning/_cnear.*.so
