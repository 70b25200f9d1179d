# Two set-up commands on a fresh machine: `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test install clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	@# opencv-contrib-python-headless replaces the plain packages (all own cv2/): an env made before the
	@# switch drops them first, and one that had both gets contrib's files laid down whole again.
	$(PY) -m pip uninstall --quiet --quiet --yes opencv-python-headless opencv-python
	$(PY) -m pip install --quiet -e '.[dev]'
	$(PY) -c "import cv2; cv2.ximgproc.createDTFilter" 2>/dev/null \
		|| $(PY) -m pip install --quiet --force-reinstall --no-deps opencv-contrib-python-headless
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/lightstereo demo -o demo_out

test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist worksteal --durations=10

clean:
	rm -rf $(VENV) demo_out .pytest_cache
