# Python side: virtual environment, pytest on the packaged FMUs, the paper demo.
# Included from the top-level Makefile, which defines the `fmus` target
# (target/fmu/EkfAllocator.fmu and target/fmu/PlanarArm.fmu).
#
# PYTHON chooses the interpreter the venv is made from (`make demo PYTHON=python3.12`); the pins
# of requirements.txt need CPython >= PYTHON_MIN. VENV_PY is the venv's own interpreter, which
# every recipe uses (VENV, VENV_PY and VENV_STAMP are named in the top-level Makefile).

PYTHON      ?= python3
PYTHON_MIN  := 3.11
SSP         := target/fmu/PaperSystem.ssp
PYTEST_ARGS ?=

# The goals that need Python. For them the interpreter is checked when the Makefile is read, so
# that a wrong one stops make at once, before the Rust build, with one line saying what to do.
comma := ,
PYTHON_GOALS := venv ssp pytest test-pinocchio demo test validate fmus test-platforms test-win64 check-binaries test-importers study bench-study test-study-dask
ifneq ($(filter $(PYTHON_GOALS),$(MAKECMDGOALS)),)
# "<base prefix> <version>": the same for an interpreter and for a venv made from it.
PY_ID_CODE := import sys; print(sys.base_prefix, "%d.%d.%d" % sys.version_info[:3])
PY_ID   := $(shell $(PYTHON) -c '$(PY_ID_CODE)' 2>/dev/null)
PY_OK   := $(shell $(PYTHON) -c 'import sys, ensurepip; print(sys.version_info >= ($(subst .,$(comma),$(PYTHON_MIN)),))' 2>/dev/null)
ifeq ($(PY_ID),)
$(error PYTHON=$(PYTHON) does not run: Python >= $(PYTHON_MIN) is needed; name one with `make $(MAKECMDGOALS) PYTHON=python3.11`)
endif
ifneq ($(PY_OK),True)
$(error PYTHON=$(PYTHON) is Python $(lastword $(PY_ID))$(if $(PY_OK),, without ensurepip (Debian: apt-get install python3-venv)); the pins of requirements.txt need CPython >= $(PYTHON_MIN): run `make $(MAKECMDGOALS) PYTHON=python3.11` (or newer))
endif
# A venv made from another interpreter (or whose interpreter is gone) is made again.
VENV_ID := $(shell $(VENV_PY) -c '$(PY_ID_CODE)' 2>/dev/null)
VENV_STALE := $(if $(wildcard $(VENV)),$(filter-out $(PY_ID),$(VENV_ID))$(if $(VENV_ID),,gone))
endif

# Rebuilt when requirements.txt changes (the stamp records the last install) and when the venv
# does not match PYTHON.
$(VENV_STAMP): requirements.txt $(if $(VENV_STALE),venv-stale)
	$(if $(VENV_STALE),rm -rf $(VENV))
	$(PYTHON) -m venv $(VENV)
	$(VENV_PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

.PHONY: venv venv-stale ssp pytest demo

venv: $(VENV_STAMP)

venv-stale:
	@echo "$(VENV) was made from another Python ($(or $(VENV_ID),none that runs)); making it again from $(PY_ID)"

# The SSP wraps the FMUs, so it is rebuilt whenever `fmus` runs.
ssp: fmus
	$(CARGO) run --quiet --release -p eka-tools --bin fmu-package -- --ssp --fmu-dir target/fmu --out $(SSP)

# ecospy's libecosc.so links libtbb.so.12, which its wheel does not carry: Debian's libtbb12,
# installed here unless present.
pytest: fmus ssp chain-probe wheel $(VENV_STAMP)
	@dpkg-query -W -f='$${Status}' libtbb12 2>/dev/null | grep -q 'install ok installed' || \
	  { apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libtbb12; }
	$(VENV_PY) -m pytest tests/python -q $(PYTEST_ARGS)

# `make test` runs pytest too (the top-level Makefile's own test prerequisites stay as they are).
test: pytest

# fmpy's validate_fmu runs in the venv (the recipe is the top-level Makefile's).
validate: $(VENV_STAMP)

demo: fmus ssp $(VENV_STAMP)
	$(VENV_PY) tests/python/figures.py --fmu-dir target/fmu --out out
	$(VENV_PY) tests/python/robot_figure.py --fmu-dir target/fmu --out out
