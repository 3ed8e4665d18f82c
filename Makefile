# The EKF allocator's FMUs (FMI 2.0 and 3.0), its C API and their tests. `make` alone prints
# mk/help.txt, the one list of the targets (tests/python/test_make.py checks that it names every
# .PHONY target here). Make holds the graph of real files (the venv's stamps, the libraries, the C
# programs); the longer recipes are subcommands of scripts/build.sh ($(RUN)).

.DEFAULT_GOAL := help

# ---- What a user may set: `make <target> VAR=value` (defaults after ?=)
CARGO     ?= cargo
ifeq ($(origin CC),default)
CC        := gcc
endif
CFLAGS    ?= -std=c99 -O1 -g
CXXFLAGS  ?= -std=c++17 -O1 -g
# The interpreter .venv is made from (the pins of requirements.txt need CPython >= PYTHON_MIN).
PYTHON    ?= python3
PYTHON_MIN := 3.11
PYTEST_ARGS ?=
# The platforms of every FMU's libraries, and aarch64 Linux for FMI 3.0 only (docs/fmi3.md).
# PLATFORMS=linux64 needs no mingw or wine; AARCH64= (empty) builds and tests no aarch64.
# `make demo` and `make test` alone build for this machine only (linux64, no aarch64), unless
# given PLATFORMS or AARCH64; every other goal (fmus, test-deep, ...) builds them all. Exported,
# so that the tests' own `make print-platforms` answers the same.
ifneq ($(MAKECMDGOALS),)
ifeq ($(filter-out demo test,$(MAKECMDGOALS)),)
PLATFORMS ?= linux64
AARCH64   ?=
endif
endif
PLATFORMS ?= linux64 win64
AARCH64   ?= aarch64-linux
export PLATFORMS AARCH64
PLATFORMS3 = $(PLATFORMS) $(AARCH64)
FMU_DIR   := target/fmu
FMU3_DIR  := target/fmu3
FUZZ_SEQUENCES   ?= 440000
FUZZ_SEED        ?= 1
# Benchmarks and the study (STUDY_SCHEDULER, STUDY_CASES, STUDY_PAIR: scripts/study.py reads them).
BENCH_OUT        ?= out
BENCH_SCHEDULER  ?= $(STUDY_SCHEDULER)
BENCH_PYTHON     ?= $(if $(wildcard .venv/bin/python),.venv/bin/python,python3)
STUDY_ARGS       ?=
ROBOT_CXXFLAGS   ?= -std=c++17 -O3 -DNDEBUG -Wall -Wextra
# scripts/build.sh reads the rest from the environment, where make puts its command line's (the
# script's head lists them and their defaults): install's PREFIX, LIBDIR, INCLUDEDIR, DESTDIR; the
# test sizes and tolerances; the benchmarks' (ROBOT_CALLS, ...); test-importers' FMUSIM_SRC, ...

# ---- Names used below
VENV        := .venv
VENV_PY     := $(VENV)/bin/python
VENV_STAMP  := $(VENV)/.requirements.stamp
BUILD_STAMP := $(VENV)/.build-requirements.stamp
LIB         := target/release/libekf_allocator.so
SSP         := target/fmu/PaperSystem.ssp
FMU_PACKAGE := $(CARGO) run --quiet --release -p eka-tools --bin fmu-package --
MODELS       = $(shell $(FMU_PACKAGE) --list | cut -d' ' -f1)
MODELS3      = $(shell $(FMU_PACKAGE) --fmi3 --list | cut -d' ' -f1)
# The robot pairs `make fmus` ships, as NAME URDF TIP TASK rows (URDFs cite their sources).
SHIPPED_ROBOTS := Panda packaging/robots/panda.urdf panda_hand_tcp pose \
                  UR5 packaging/robots/ur5.urdf tool0 position
SHIPPED_ROBOT_NAMES := Panda UR5
SHIPPED_PAIRS = $(foreach n,$(SHIPPED_ROBOT_NAMES),$(n)Allocator $(n)Arm)
C_MODELS ?= $(MODELS) $(SHIPPED_PAIRS)
C_MODELS3 = $(MODELS3) $(SHIPPED_PAIRS)
# The FMUs' cdylibs: one per model (src/fmus/<id>), the generic robot ones; their FMI 3.0 forms.
FMU_CRATES  := $(shell sed -n '/^\[package\]/,/^$$/s/^name = "\(.*\)"$$/-p \1/p' src/fmus/*/Cargo.toml) \
               -p eka-robot-allocator -p eka-robot-arm
FMU3_CRATES := -p 'eka-*-fmi3'
ZIG_TARGET   := x86_64-unknown-linux-gnu.2.17
WIN64_TARGET := x86_64-pc-windows-gnu
# cargo-zigbuild (requirements-build.txt) finds zig as `python3 -m ziglang`: the venv first on PATH.
# Its own target directory: for x86-64 it links the host's build scripts and proc macros with zig
# too, which in the shared one made the next plain build rebuild them and everything above.
ZIGBUILD     := PATH="$(CURDIR)/$(VENV)/bin:$$PATH" CARGO_TARGET_DIR=target/zig $(CARGO) zigbuild --quiet --release
WARN         := -Wall -Wextra -Werror -pedantic
# The FMI headers the pinned fmpy ships (never copied), asked of the venv as a recipe runs.
FMI_HEADERS  ?= $$(scripts/build.sh fmi-headers)
# Linked as -lekf_allocator: the executable needs libekf_allocator.so, found through the rpath.
NATIVE_LDFLAGS := -Ltarget/release -Wl,-rpath,$(CURDIR)/target/release -lekf_allocator -lm
# The suppression: Rust std's thread handle, reported "possibly lost" (the file says why).
VALGRIND := valgrind -q --leak-check=full --errors-for-leak-kinds=definite,indirect --error-exitcode=9 \
  --suppressions=$(CURDIR)/tests/valgrind/rust-std.supp
# scripts/build.sh's tools: these three exported; CC, CXX and CFLAGS it defaults as make does.
export CARGO VENV_PY VALGRIND
RUN := scripts/build.sh
# Every run's temporary files go under target/tmpdir (made first: tools fall back to /tmp without
# it; cargo's target/tmp holds its tests' lasting files); `make test` checks that none are left.
export TMPDIR := $(CURDIR)/target/tmpdir
$(shell mkdir -p target/tmpdir)
# pytest keeps no cache in the tree, and of its temporary folders only a failed test's, in
# target/pytest (emptied by the next run); the makes its tests run get no test-fresh-clone --trace.
PYTEST = MAKEFLAGS='$(filter-out --trace,$(MAKEFLAGS))' $(VENV_PY) -m pytest -p no:cacheprovider \
  --basetemp=$(CURDIR)/target/pytest -o tmp_path_retention_policy=failed
KDL_PEER := target/robot-bench/kdl_peer
PIN_PEER := target/robot-bench/pin_peer
ROBUST_ENV    = FMU_DIR=$(FMU_DIR) ABI_LOGGER=target/c/libabi_logger.so
IMPORTERS    := target/importers
FMUSIM_BIN   := $(IMPORTERS)/fmusim-build/fmusim
OMS_LIB      := $(IMPORTERS)/omsimulator-build/src/OMSimulatorLib/libOMSimulator.so

# ---- Python: the venv, checked before anything is built for the goals that need it
PYTHON_GOALS := venv check ssp pytest pytest-deep test-deep test-pinocchio demo test validate fmus test-platforms test-win64 \
  check-binaries test-importers study bench-study test-study-dask model-description mutation-check wheel
ifneq ($(filter $(PYTHON_GOALS),$(MAKECMDGOALS)),)
PY_ERROR := $(shell scripts/build.sh python-check '$(PYTHON)' $(PYTHON_MIN) $(MAKECMDGOALS))
ifneq ($(PY_ERROR),)
$(error $(PY_ERROR))
endif
VENV_STALE := $(shell scripts/build.sh venv-stale '$(PYTHON)' $(VENV))
endif

# Made again when requirements.txt changes, or when the venv is not of PYTHON. With it, the
# libclang that bindgen loads to read fmpy's FMI headers (eka-fmi-sys).
$(VENV_STAMP): requirements.txt $(if $(VENV_STALE),venv-stale)
	@$(RUN) debian libclang
	$(if $(VENV_STALE),rm -rf $(VENV))
	$(PYTHON) -m venv $(VENV)
	$(VENV_PY) -m pip install --quiet --disable-pip-version-check --no-compile -r requirements.txt
	touch $@
# The build tools (cargo-zigbuild, zig, maturin), in the same venv, after fmpy's FMI headers.
$(BUILD_STAMP): requirements-build.txt $(VENV_STAMP)
	$(PYTHON) -m venv $(VENV)
	$(VENV_PY) -m pip install --quiet --disable-pip-version-check --no-compile -r requirements-build.txt
	touch $@

.PHONY: help clean venv venv-stale lib lib-linux64 lib-win64 lib3-linux64 lib3-win64 lib3-aarch64-linux fmus fmus3 eka-fmu \
  robot-fmus robots-list shipped-robot-fmus print-shipped-robots print-platforms wheel ssp demo install uninstall header model-description
help:
	@cat mk/help.txt
clean:
	rm -rf target out .venv .pytest_cache
	find . -path ./.git -prune -o \( -name __pycache__ -o -name .pytest_cache \) -type d -prune -exec rm -rf {} +
venv: $(VENV_STAMP)
venv-stale:
	@echo "$(VENV_STALE)"

# ---- The libraries, one build per platform, and the FMUs packaged from them
lib:
	$(CARGO) build --release -p ekf_allocator --lib
# glibc 2.17 by cargo-zigbuild, win64 by mingw (system DLLs only); lib3-<p> is lib-<p>: one build.
lib-linux64: $(BUILD_STAMP)
	$(ZIGBUILD) $(FMU_CRATES) $(FMU3_CRATES) --target $(ZIG_TARGET)
lib3-linux64 lib3-win64: lib3-%: lib-%
lib3-aarch64-linux: $(BUILD_STAMP)
	@$(RUN) rust-target aarch64-unknown-linux-gnu
	$(ZIGBUILD) $(FMU3_CRATES) --target aarch64-unknown-linux-gnu.2.17
lib-win64: mingw $(VENV_STAMP)
	@$(RUN) rust-target $(WIN64_TARGET)
	$(CARGO) build --quiet --release $(FMU_CRATES) $(FMU3_CRATES) --target $(WIN64_TARGET)

fmus: lib fmus3 $(addprefix lib-,$(PLATFORMS)) shipped-robot-fmus
	$(FMU_PACKAGE) $(addprefix --platform ,$(PLATFORMS)) --out $(FMU_DIR)
fmus3: $(addprefix lib3-,$(PLATFORMS3))
	$(FMU_PACKAGE) --fmi3 $(addprefix --platform ,$(PLATFORMS3)) --out $(FMU3_DIR)
# eka-fmu carries the generic robot libraries built, and writes a robot's pair with no compiler.
eka-fmu: $(addprefix lib-,$(PLATFORMS)) $(addprefix lib3-,$(PLATFORMS3))
	EKA_FMU_PLATFORMS="$(PLATFORMS3)" $(CARGO) build --quiet --release -p eka-fmu
# Written on every `make fmus`, so a `make robot-fmus NAME=Panda` into target/fmu is undone.
shipped-robot-fmus: eka-fmu
	@$(RUN) shipped-robot-fmus $(FMU_DIR) $(FMU3_DIR) $(SHIPPED_ROBOTS)
print-shipped-robots:
	@$(RUN) print-shipped-robots $(SHIPPED_ROBOTS)
print-platforms:
	@echo $(PLATFORMS)
# Only the executable: listing the tips needs none of the libraries it carries.
robots-list: $(VENV_STAMP)
	EKA_FMU_PLATFORMS="$(PLATFORMS3)" $(CARGO) build --quiet --release -p eka-fmu
	@$(RUN) robots-list
# make exports command-line variables to every recipe, expanding them: a `$(shell ...)` in one
# would run then. These are read only unexpanded ($(value)) and single-quoted, by `arg`: a quote,
# a space or a `$(...)` in a value is a character of it, and eka-fmu refuses what is not valid.
unexport URDF TIP TASK NAME FMI TS
arg = '$(subst ','\'',$(value $(1)))'
ROBOT_OUT = $(if $(filter command line,$(origin FMU_DIR)),$(call arg,FMU_DIR),$(if $(filter 3,$(value FMI)),$(FMU3_DIR),$(FMU_DIR)))
robot-fmus: eka-fmu
	@$(RUN) robot-fmus $(call arg,URDF) $(call arg,TIP) $(call arg,TASK) $(call arg,NAME) \
	  $(if $(value FMI),$(call arg,FMI),2) $(ROBOT_OUT) $(call arg,TS)
wheel: $(addprefix lib-,$(PLATFORMS)) $(addprefix lib3-,$(PLATFORMS3))
	@$(RUN) wheel '$(PLATFORMS3)'
# The SSP wraps the FMUs, so it is rebuilt whenever `fmus` runs.
ssp: fmus
	$(FMU_PACKAGE) --ssp --fmu-dir target/fmu --out $(SSP)
demo: fmus ssp $(VENV_STAMP)
	$(VENV_PY) tests/python/figures.py --fmu-dir target/fmu --out out
	$(VENV_PY) tests/python/robot_figure.py --fmu-dir target/fmu --out out
install: lib
install uninstall:
	@$(RUN) $@
header:
	@$(RUN) header
model-description: $(VENV_STAMP)
	$(CARGO) run --quiet --bin fmu-package -- --write-top-level

# ---- C programs (their folders: the first rule). Those that load FMUs use the venv's FMI headers.
vpath %.c tests/c tests/platforms
target/c target/c/aarch64 target/win64 target/robot-bench:
	mkdir -p $@
target/c/%: %.c tests/c/check.h tests/c/xml_attr.h tests/c/file_uri.h $(VENV_STAMP) | target/c
	$(CC) $(CFLAGS) $(WARN) -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm
target/c/aarch64/%: %.c tests/c/check.h tests/c/xml_attr.h $(VENV_STAMP) | aarch64-tools target/c/aarch64
	aarch64-linux-gnu-gcc $(CFLAGS) $(WARN) -DFMI3_PLATFORM='"aarch64-linux"' -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm
target/c/libabi_logger.so: tests/c/abi_logger.c $(VENV_STAMP) | target/c
	$(CC) $(CFLAGS) $(WARN) -I"$(FMI_HEADERS)" -shared -fPIC -o $@ $<
# -O2: the loops of a master built for speed (the frame's cost is measured, not the C's).
target/c/bench_%: tests/c/bench_%.c $(wildcard tests/c/*.h) $(VENV_STAMP) | lib target/c
	$(CC) -std=c99 -O2 -g $(WARN) -I"$(FMI_HEADERS)" -Iinclude -o $@ $< -ldl $(NATIVE_LDFLAGS)
target/win64/%.exe: %.c $(VENV_STAMP) | mingw target/win64
	x86_64-w64-mingw32-gcc -std=c99 -O1 $(WARN) -I"$(FMI_HEADERS)" -o $@ $<
# Test only, beside the driver, never in an FMU (tests/platforms/bcryptprimitives.c says why).
target/win64/bcryptprimitives.dll: tests/platforms/bcryptprimitives.c | mingw target/win64
	x86_64-w64-mingw32-gcc -std=c99 -O1 $(WARN) -shared -o $@ $< -ladvapi32
# The C API's programs link the library `lib` (order-only) builds: the driver as C and C++, the
# README's example, and programs built against older releases' headers (scripts/build.sh).
target/c/native_driver target/c/native_driver_cxx: tests/c/native_driver.c tests/c/check.h tests/c/eka_check.h \
  include/ekf_allocator.h | lib target/c
	$(if $(filter %_cxx,$@),$(CXX) -x c++ $(CXXFLAGS),$(CC) $(CFLAGS)) $(WARN) -Iinclude -o $@ $< -x none $(NATIVE_LDFLAGS)
target/c/quickstart: examples/c/quickstart.c include/ekf_allocator.h | lib target/c
	$(CC) -std=c99 $(WARN) -Iinclude -o $@ $< $(NATIVE_LDFLAGS)
target/c/older/ekf_allocator.h target/c/first/ekf_allocator.h: include/ekf_allocator.h
	$(RUN) old-header $(notdir $(@D)) $< $@
target/c/older_header_driver: tests/c/older_header_driver.c tests/c/check.h target/c/older/ekf_allocator.h | lib
	$(CC) $(CFLAGS) $(WARN) -Itarget/c/older -o $@ $< $(NATIVE_LDFLAGS)
target/c/first/first_header_driver: tests/c/first_header_driver.c tests/c/first_abi_stub.c target/c/first/ekf_allocator.h
	@$(RUN) first-header-driver $@ $< tests/c/first_abi_stub.c

# ---- Tests: `make test` (the README's test command) and `make test-deep`, what CI runs (.ci/run)
.PHONY: test test-deep pytest-deep test-fresh-clone check mutation-check test-c memcheck-c test-c-native \
  test-first-header validate test-fmi3 memcheck-fmi3 test-c3 memcheck-c3 test-fuzz3 test-aarch64 \
  test-platforms check-binaries test-win64 pytest test-robot-c memcheck-robot-c robot-c-installed test-robot-examples test-robust \
  memcheck-robust robustness-totals abi-logger chain-probe test-chain test-pinocchio test-study-dask test-importers \
  importers-src fmusim omsimulator
# test: every layer's tests and its mutants on this machine's platform. test-deep: the heavy
# checks that change rarely: the other platforms under wine and qemu, valgrind, the fuzzers, CMake.
test: check mutation-check test-c test-c-native test-c3 pytest test-robot-c
	@$(RUN) leftovers
test-deep: memcheck-c memcheck-fmi3 memcheck-c3 test-fuzz3 \
  $(if $(AARCH64),test-aarch64) test-platforms pytest-deep memcheck-robot-c test-robot-examples test-robust
	@$(RUN) leftovers
check: $(VENV_STAMP)
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets -- -D warnings
	$(CARGO) test
mutation-check: $(VENV_STAMP)
	FMI_HEADERS="$(FMI_HEADERS)" CARGO=$(CARGO) scripts/mutation-check.sh
# The C drivers on every packaged FMU of each standard; memcheck-: under valgrind.
test-c memcheck-c: fmus target/c/fmu_driver valgrind-installed
	@set -e; for m in $(C_MODELS); do $(if $(filter memcheck-%,$@),$(VALGRIND)) target/c/fmu_driver $(FMU_DIR)/$$m $$m; done
test-c-native: target/c/native_driver target/c/native_driver_cxx target/c/quickstart \
  target/c/older_header_driver valgrind-installed test-first-header
	@$(RUN) test-c-native
test-first-header: target/c/first/first_header_driver | lib
	@$(RUN) test-first-header
validate: fmus $(VENV_STAMP)
	$(RUN) validate $(addprefix $(FMU_DIR)/,$(addsuffix .fmu,$(MODELS) $(SHIPPED_PAIRS)))
test-fmi3: fmus
	$(CARGO) test -p eka-fmi3
	FMU_DIR=$(FMU_DIR) FMU3_DIR=$(FMU3_DIR) $(PYTEST) -q tests/python/test_fmi3.py
test-c3 memcheck-c3: fmus target/c/fmi3_driver valgrind-installed
	@set -e; for m in $(C_MODELS3); do $(if $(filter memcheck-%,$@),$(VALGRIND)) target/c/fmi3_driver $(FMU3_DIR)/$$m $$m; done
memcheck-fmi3: valgrind-installed $(VENV_STAMP)
	FMI3_FUZZ_SEQUENCES=2000 CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$(VALGRIND)" $(CARGO) test -p eka-fmi3 --lib -- --test-threads=1
test-fuzz3: fmus
	FMU3_DIR=$(FMU3_DIR) $(CARGO) test --release --test fmu3_fuzz -- --ignored --nocapture
# The aarch64 libraries under qemu-user, their runs equal to x86-64's (scripts/build.sh says how).
test-aarch64: fmus target/c/fmi3_driver target/c/aarch64/fmi3_driver target/c/fmi3_loop target/c/aarch64/fmi3_loop
	@$(RUN) test-aarch64 $(FMU3_DIR) $(C_MODELS3)
test-platforms: check-binaries $(if $(filter win64,$(PLATFORMS)),test-win64)
check-binaries: fmus $(VENV_STAMP) $(if $(AARCH64),aarch64-tools)
	FMU_DIR=$(FMU_DIR) FMU3_DIR=$(FMU3_DIR) PLATFORMS3="$(PLATFORMS3)" $(PYTEST) tests/platforms -q -s
test-win64: fmus target/c/scenario target/win64/scenario.exe target/win64/bcryptprimitives.dll
	@$(RUN) test-win64 $(FMU_DIR)
# pytest: the cases not marked deep (conftest.py), a file per worker on every core (PYTEST_ARGS=-n0:
# one at a time); pytest-deep the others, one at a time. ecospy's wheel links libtbb12, not in it.
pytest pytest-deep: fmus ssp chain-probe wheel $(VENV_STAMP) study-bin | pkg-config-tool
	@$(RUN) debs libtbb12
	$(PYTEST) tests/python -q -m '$(if $(filter pytest,$@),not )deep' $(if $(filter pytest,$@),-n auto --dist loadfile) $(PYTEST_ARGS)
test-fresh-clone:
	@$(RUN) test-fresh-clone target/fresh-clone
# The robot API as its users build it: against `make install` into a private prefix.
robot-c-installed: lib | pkg-config-tool
	@$(MAKE) --no-print-directory install PREFIX=$(abspath target/robot-capi/prefix) >/dev/null
test-robot-c memcheck-robot-c: robot-c-installed valgrind-installed
	@$(RUN) $@
test-robot-examples: valgrind-installed pkg-config-tool cmake-installed
	@$(RUN) test-robot-examples
# tests/fmu_abi.rs on the packaged FMUs, --release as `make fmus` built them.
test-robust: fmus target/c/libabi_logger.so $(VENV_STAMP)
	@$(ROBUST_ENV) FUZZ_SEQUENCES=$(FUZZ_SEQUENCES) FUZZ_SEED=$(FUZZ_SEED) CC="$(CC)" $(RUN) test-robust
memcheck-robust: fmus target/c/libabi_logger.so
	@$(ROBUST_ENV) $(RUN) memcheck-robust
robustness-totals:
	@$(RUN) robustness-totals $(MAKE)
abi-logger: target/c/libabi_logger.so
# With the library: eka-chain alone resolves other features of syn, and rebuilds all above it.
chain-probe:
	$(CARGO) build --release -p ekf_allocator --lib -p eka-chain --example probe --example reach
test-chain:
	$(CARGO) test --release -p eka-chain
test-pinocchio: chain-probe $(VENV_STAMP)
	$(PYTEST) tests/python/test_chain_pinocchio.py -q $(PYTEST_ARGS)
test-study-dask: study-bin $(VENV_STAMP)
	$(PYTEST) tests/python/test_study_dask.py -q
# Optional: fmusim and OMSimulator built from the source folders given (README).
test-importers: importers-src fmus ssp venv fmusim omsimulator
	@$(RUN) test-importers $(FMU_DIR) $(IMPORTERS) $(FMUSIM_BIN) $(SSP)
importers-src:
	@$(RUN) importers-src
fmusim: $(FMUSIM_BIN) $(IMPORTERS)/fmusim_loop
omsimulator: $(IMPORTERS)/oms_loop
$(FMUSIM_BIN) $(IMPORTERS)/fmusim_loop $(OMS_LIB) $(IMPORTERS)/oms_loop: | importers-apt importers-src
	@CFLAGS='$(CFLAGS)' $(RUN) importer $@
$(FMUSIM_BIN): tests/importers/fmusim-debian.cmake
$(IMPORTERS)/fmusim_loop: tests/importers/fmusim_loop.c
$(IMPORTERS)/oms_loop: tests/importers/oms_loop.c $(OMS_LIB)

# ---- Benchmarks and the study (not tests: they take minutes)
.PHONY: bench bench-step bench-quality bench-eka-fmu bench-study study study-bin bench-robots \
  bench-robot-quality bench-ik robot-bench-peers robot-bench-flags
bench: bench-step
	@$(RUN) bench $(BENCH_OUT) $(BENCH_PYTHON)
bench-step: fmus target/c/bench_step target/c/bench_frame target/c/bench_frame_robot target/c/bench_frame3
	@$(RUN) bench-step $(BENCH_OUT) $(FMU_DIR) $(FMU3_DIR)
bench-eka-fmu: fmus $(VENV_STAMP)
	$(VENV_PY) scripts/bench_eka_fmu.py --runs 20 --markdown docs/benchmarks.md
# With BENCH_SCHEDULER (or STUDY_SCHEDULER) set, on that Dask cluster in chunks of cases.
bench-quality: $(VENV_STAMP)
	@$(RUN) bench-quality '$(strip $(BENCH_SCHEDULER))'
study-bin: $(VENV_STAMP)
	$(CARGO) build --release -p eka-tools --bin study-case --bin bench-quality
study: study-bin $(VENV_STAMP) $(if $(STUDY_PAIR),fmus)
	$(VENV_PY) scripts/study.py --out out/study $(STUDY_ARGS)
bench-study: study-bin $(VENV_STAMP)
	$(VENV_PY) scripts/bench_study.py --out $(BENCH_OUT)
# eka-chain against KDL's and Pinocchio's C++: peers rebuilt when ROBOT_CXXFLAGS changes.
target/robot-bench/cxxflags: robot-bench-flags | target/robot-bench
	@echo '$(ROBOT_CXXFLAGS)' | cmp -s - $@ || echo '$(ROBOT_CXXFLAGS)' > $@
PEER_DEPS := benches/robots/peer.hpp benches/robots/capi.hpp include/ekf_allocator.h target/robot-bench/cxxflags
$(KDL_PEER): benches/robots/kdl_peer.cpp $(PEER_DEPS) | robot-bench-debs lib
	$(CXX) $(ROBOT_CXXFLAGS) -Iinclude -I/usr/include/eigen3 -o $@ $< -lorocos-kdl $(NATIVE_LDFLAGS)
$(PIN_PEER): benches/robots/pin_peer.cpp $(PEER_DEPS) $(VENV_STAMP) | robot-bench-debs lib
	@ROBOT_CXXFLAGS='$(ROBOT_CXXFLAGS)' NATIVE_LDFLAGS='$(NATIVE_LDFLAGS)' $(RUN) pin-peer $@ $<
robot-bench-peers: $(KDL_PEER) $(PIN_PEER)
bench-robots: $(PIN_PEER)
bench-robots bench-robot-quality bench-ik: $(KDL_PEER) $(VENV_STAMP)
	@ROBOT_CXXFLAGS='$(ROBOT_CXXFLAGS)' $(RUN) $@

# ---- Tools from Debian, each installed only when missing (the script names the packages)
.PHONY: valgrind-installed pkg-config-tool cmake-installed mingw aarch64-tools robot-bench-debs importers-apt
valgrind-installed pkg-config-tool cmake-installed mingw aarch64-tools robot-bench-debs importers-apt:
	@$(RUN) debian $@
