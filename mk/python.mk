# Python side: virtual environment, pytest on the packaged FMUs, the paper demo.
# Included from the top-level Makefile, which defines the `fmus` target
# (target/fmu/EkfAllocator.fmu and target/fmu/PlanarArm.fmu).

VENV        := .venv
PYTHON      := $(VENV)/bin/python
VENV_STAMP  := $(VENV)/.requirements.stamp
SSP         := target/fmu/PaperSystem.ssp
PYTEST_ARGS ?=

# Rebuilt only when requirements.txt changes (the stamp records the last install).
$(VENV_STAMP): requirements.txt
	python3 -m venv $(VENV)
	$(PYTHON) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

.PHONY: venv ssp pytest demo

venv: $(VENV_STAMP)

# The SSP wraps the FMUs, so it is rebuilt whenever `fmus` runs.
ssp: fmus $(VENV_STAMP)
	$(PYTHON) packaging/make_ssp.py --fmu-dir target/fmu --out $(SSP)

# ecospy's libecosc.so links libtbb.so.12, which its wheel does not carry: Debian's libtbb12,
# installed here unless present.
pytest: fmus ssp $(VENV_STAMP)
	@dpkg-query -W -f='$${Status}' libtbb12 2>/dev/null | grep -q 'install ok installed' || \
	  { apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libtbb12; }
	$(PYTHON) -m pytest tests/python -q $(PYTEST_ARGS)

# `make test` runs pytest too (the top-level Makefile's own test prerequisites stay as they are).
test: pytest

demo: fmus $(VENV_STAMP)
	$(PYTHON) tests/python/figures.py --fmu-dir target/fmu --out out
