# `make play` and `make test` both create .venv/ on first use; nothing else is needed on a fresh machine.
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
PYTHON ?= python3
ARGS   ?=

# MediaPipe 0.10.14 (the webcam cell's pose model) declares opencv-contrib-python, which would replace the
# opencv-python-headless the project uses (both own the `cv2` package). It is installed without its declared
# dependencies; the ones it needs (absl-py, attrs, flatbuffers, protobuf < 5) are in pyproject.toml.
MEDIAPIPE := $(PY) -m pip install --quiet --disable-pip-version-check --no-deps 'mediapipe==0.10.14'

.PHONY: play test check lint bench setup system-deps clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	$(MEDIAPIPE)
	@# The tracker's and the optical front end's compiled kernels (numba), once per machine: without this the
	@# first game or test to track a frame would wait for the compiler (about half a minute).
	$(PY) -c "from mocap.track import kernels as t; from mocap.optical import kernels as o; \
	  print(f'compiled the tracking and optical kernels in {t.warm_up() + o.warm_up():.0f} s CPU')"
	touch $(STAMP)

setup: $(STAMP)

play: setup
	$(PY) main.py $(ARGS)

# Debian packages the tests need: espeak-ng synthesizes the spoken commands the speech tests recognise; chromium
# and its driver open the therapist's station in a real headless browser.
system-deps:
	@missing=""; \
	command -v espeak-ng >/dev/null 2>&1 || missing="$$missing espeak-ng"; \
	command -v chromium >/dev/null 2>&1 || missing="$$missing chromium"; \
	command -v chromedriver >/dev/null 2>&1 || missing="$$missing chromium-driver"; \
	[ -z "$$missing" ] || { \
	  echo "installing$$missing (speech and browser tests)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  { $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq $$missing >/dev/null; } \
	    || echo "could not install$$missing: the tests that need them will be skipped"; }

# The walls and the style first (a wrong import arrow fails here), then every test on both cores. xdist keeps
# each file on one worker, so a module's shared fixture (the in-process app, the autoplay tour's one run, a
# calibrated session) is built once; each worker keeps BLAS to one thread, so two workers share two cores without
# oversubscribing them. Timings belong to `make bench`, not here.
PYTEST := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(PY) -m pytest -q -n 2 --dist loadfile --durations=15

lint: setup
	$(VENV)/bin/lint-imports
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

test: lint system-deps
	$(PYTEST) $(ARGS)

# The fast tier for a developer's loop: no `slow` cases, no subprocess autoplay.
check: lint
	$(PYTEST) -m "not slow and not autoplay" $(ARGS)

bench: setup
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,bench]'
	$(PY) -m bench $(ARGS)

clean:
	rm -rf $(VENV) *.egg-info screenshots
