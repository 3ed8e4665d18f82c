# Importers built from source: fmusim (Reference-FMUs) and OMSimulator run the paper's scenario
# and are checked against fmpy. Optional and not part of `make test`: neither is on PyPI and CI
# cannot fetch their sources, so the folders are given on the command line.
#
#   make test-importers FMUSIM_SRC=<Reference-FMUs at c8d4e6d> OMSIMULATOR_SRC=<OMSimulator at
#        acb56d9d, with its 3rdParty submodule at 1168b8e checked out in it>
#
# Both are configured and built out of tree, under target/importers/ (niced, IMPORTERS_JOBS
# jobs); the source folders are only read. tests/importers/pins.sha256 fingerprints the pinned
# versions and a folder that does not match is refused. fmusim links Debian's CVODE, libxml2,
# zlib and minizip (tests/importers/fmusim-debian.cmake) instead of the copies its scripts
# download; OMSimulator builds its own 3rdParty folder. tests/importers/check_importers.py runs
# the checks and prints each importer's figures.

FMUSIM_SRC      ?=
OMSIMULATOR_SRC ?=
IMPORTERS_DIR   := target/importers
IMPORTERS_JOBS  ?= 2
IMPORTERS_NICE  ?= nice -n 15
IMPORTERS_APT   := cmake make g++ pkg-config libsundials-dev libxml2-dev zlib1g-dev libminizip-dev
FMUSIM_BUILD    := $(IMPORTERS_DIR)/fmusim-build
FMUSIM_BIN      := $(FMUSIM_BUILD)/fmusim
FMUSIM_LOOP     := $(IMPORTERS_DIR)/fmusim_loop
OMS_BUILD       := $(IMPORTERS_DIR)/omsimulator-build
OMS_LIB         := $(OMS_BUILD)/src/OMSimulatorLib/libOMSimulator.so
OMS_LOOP        := $(IMPORTERS_DIR)/oms_loop
IMPORTERS_CHECK  = $(VENV_PY) tests/importers/check_importers.py --fmu-dir $(FMU_DIR) \
                   --work $(IMPORTERS_DIR)/run

.PHONY: test-importers importers-apt importers-src fmusim omsimulator

# Debian's packages, installed only when one is missing.
importers-apt:
	@missing=$$(for p in $(IMPORTERS_APT); do \
	  dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q 'ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing $$missing"; \
	  sudo=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$sudo apt-get install -y -qq $$missing; \
	fi

# Both folders given and at the pinned versions.
importers-src:
	@for v in FMUSIM_SRC=$(FMUSIM_SRC) OMSIMULATOR_SRC=$(OMSIMULATOR_SRC); do \
	  [ -n "$${v#*=}" ] && [ -d "$${v#*=}" ] || { echo "$${v%%=*} must name a source folder (see README, make test-importers)"; exit 2; }; done
	@grep -v '^#' tests/importers/pins.sha256 | while read -r hash var path; do \
	  case $$var in FMUSIM_SRC) root='$(FMUSIM_SRC)';; *) root='$(OMSIMULATOR_SRC)';; esac; \
	  echo "$$hash  $$root/$$path"; done | sha256sum --quiet -c - \
	  || { echo "a source folder is not at the version pinned in tests/importers/pins.sha256"; exit 2; }

# fmusim 0.0.39 against Debian's libraries; FMUSIM_VERSION is a C string literal (build/build.py).
$(FMUSIM_BIN): tests/importers/fmusim-debian.cmake | importers-apt importers-src
	@mkdir -p $(FMUSIM_BUILD)
	$(IMPORTERS_NICE) cmake -S $(FMUSIM_SRC)/fmusim -B $(FMUSIM_BUILD) -DCMAKE_BUILD_TYPE=Release \
	  '-DFMUSIM_VERSION="0.0.39"' -DCMAKE_PROJECT_FMUSim_INCLUDE=$(CURDIR)/$< \
	  -DEKA_DEPS_DIR=$(CURDIR)/$(FMUSIM_BUILD)/deps -DCMAKE_C_FLAGS=-DSUN_COMM_NULL=NULL \
	  "-DCMAKE_C_STANDARD_LIBRARIES=-lminizip $$(pkg-config --static --libs libxml-2.0)"
	$(IMPORTERS_NICE) $(MAKE) -C $(FMUSIM_BUILD) -j$(IMPORTERS_JOBS) fmusim
	$@ --version

# The closed loop over fmusim's FMI 2.0 layer: our file under -Werror, theirs as they are.
$(FMUSIM_LOOP): tests/importers/fmusim_loop.c | importers-src
	@mkdir -p $(IMPORTERS_DIR)/fmusim-loop-obj
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I$(FMUSIM_SRC)/include -c -o $(IMPORTERS_DIR)/fmusim-loop-obj/loop.o $<
	$(CC) -std=gnu11 -O1 -g -I$(FMUSIM_SRC)/include -c -o $(IMPORTERS_DIR)/fmusim-loop-obj/FMI.o $(FMUSIM_SRC)/src/FMI.c
	$(CC) -std=gnu11 -O1 -g -I$(FMUSIM_SRC)/include -c -o $(IMPORTERS_DIR)/fmusim-loop-obj/FMI2.o $(FMUSIM_SRC)/src/FMI2.c
	$(CC) -o $@ $(addprefix $(IMPORTERS_DIR)/fmusim-loop-obj/,loop.o FMI.o FMI2.o) -ldl

# OMSimulator's library only (no executable, GUI or test suite), from its own 3rdParty folder.
$(OMS_LIB): | importers-apt importers-src
	@mkdir -p $(OMS_BUILD)
	$(IMPORTERS_NICE) cmake -S $(OMSIMULATOR_SRC) -B $(OMS_BUILD) -DCMAKE_BUILD_TYPE=Release \
	  -DOMS_ENABLE_OMSimulator=OFF
	$(IMPORTERS_NICE) $(MAKE) -C $(OMS_BUILD) -j$(IMPORTERS_JOBS) OMSimulatorLib

# OMSimulator validates an SSD against the SSP schema it finds beside its library (as in its pip
# package); without it, it only warns. The link points at the source folder's schema/.
$(OMS_LOOP): tests/importers/oms_loop.c $(OMS_LIB) | importers-src
	ln -sfn $(abspath $(OMSIMULATOR_SRC))/schema $(dir $(OMS_LIB))schema
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I$(OMSIMULATOR_SRC)/include -o $@ $< \
	  -L$(dir $(OMS_LIB)) -Wl,-rpath,$(CURDIR)/$(dir $(OMS_LIB)) -lOMSimulator -lm

fmusim: $(FMUSIM_BIN) $(FMUSIM_LOOP)
omsimulator: $(OMS_LOOP)

# importers-src first: missing folders are reported before anything is built.
test-importers: importers-src fmus ssp venv fmusim omsimulator
	$(IMPORTERS_CHECK) --fmusim-loop $(FMUSIM_LOOP) --fmusim $(FMUSIM_BIN) \
	  --oms-loop $(OMS_LOOP) --ssp $(SSP)
