# `make play` and `make test` both create .venv/ on first use; nothing else is needed on a fresh machine.
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
PYTHON ?= python3
ARGS   ?=

.PHONY: play test bench setup system-deps clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

play: setup
	$(PY) main.py $(ARGS)

# Debian packages the tests need: espeak-ng synthesizes the spoken commands the speech tests recognise.
system-deps:
	@command -v espeak-ng >/dev/null 2>&1 || { \
	  echo "installing espeak-ng (for the speech tests)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  { $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq espeak-ng >/dev/null; } \
	    || echo "could not install espeak-ng: the speech tests will be skipped"; }

test: setup system-deps
	$(PY) -m pytest -q $(ARGS)

bench: setup
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,bench]'
	$(PY) -m bench $(ARGS)

clean:
	rm -rf $(VENV) *.egg-info screenshots
