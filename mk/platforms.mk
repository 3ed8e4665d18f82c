# Platforms: every FMU ships one library per platform of PLATFORMS, each built to load on the
# oldest machines it can, and tested where it is meant to run. Included by the top-level
# Makefile, whose `fmus` packages $(PACKAGE_LIBS) (every test of the FMUs, `make test-c`,
# `test-robust`, `memcheck-c`, pytest, loads these shipped binaries from target/fmu).
#
#   make lib-linux64     the linux64 library for glibc 2.17 (manylinux2014): cargo-zigbuild and
#                        zig, pinned in requirements-build.txt and installed into .venv
#   make lib-win64       the win64 DLL: rustup's x86_64-pc-windows-gnu target, linked by Debian's
#                        mingw-w64 (the recipe adds the target and the package when missing),
#                        statically: it imports Windows system DLLs only
#   make check-binaries  tests/platforms/test_binaries.py: the glibc symbol versions of every .so
#                        (x86-64 and aarch64) and the imports of every .dll in every FMU of both
#                        standards, and that the check fails on a plain `cargo build` and on a
#                        DLL linked to mingw's runtime
#   make test-win64      tests/platforms/scenario.c, the paper's 62 s scenario through the fmi2*
#                        exports: natively over the linux64 libraries, and built by mingw under
#                        Debian's wine64 (installed when missing) over the win64 DLLs; the end
#                        effector may differ by SCENARIO_TOL (1e-12 m) at most
#   make test-platforms  both (test-win64 only when PLATFORMS has win64); part of `make test`
#
# PLATFORMS=linux64 builds, packages and tests without Windows: no mingw, no wine, no root.

ZIG_TARGET   := x86_64-unknown-linux-gnu.2.17
WIN64_TARGET := x86_64-pc-windows-gnu
# Each platform's libraries are in target/<its target triple>/release (fmu-package --platform).
PACKAGE_LIBS  = $(addprefix --platform ,$(PLATFORMS))
# The build tools have their own requirements file and stamp (BUILD_STAMP, named in the
# Makefile with PLATFORMS) in the project's venv.
MINGW_CC     := x86_64-w64-mingw32-gcc
MINGW_CFLAGS := -std=c99 -O1 -Wall -Wextra -Werror -pedantic
WINE         := /usr/lib/wine/wine64
WINE_ENV      = WINEPREFIX=$(CURDIR)/target/wine WINEDEBUG=-all WINEDLLOVERRIDES='mscoree,mshtml='
SCENARIO     := target/c/scenario
WIN64_DIR    := target/win64
SCENARIO_EXE := $(WIN64_DIR)/scenario.exe
SHIM_DLL     := $(WIN64_DIR)/bcryptprimitives.dll
SCENARIO_TOL ?= 1e-12

# $(call need-apt,COMMAND,PACKAGE): install PACKAGE from Debian's archive when COMMAND is missing.
need-apt = command -v $(1) >/dev/null 2>&1 || { echo "$(1) is missing: installing $(2)"; \
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(2); } || \
  { echo "cannot install $(2): install it, or leave Windows out with PLATFORMS=linux64" >&2; exit 1; }; }

.PHONY: lib-linux64 lib-win64 mingw check-binaries test-win64 test-platforms

fmus: $(addprefix lib-,$(PLATFORMS))

$(BUILD_STAMP): requirements-build.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV_PY) -m pip install --quiet --disable-pip-version-check -r requirements-build.txt
	touch $@

# cargo-zigbuild finds zig as `python3 -m ziglang`, hence the venv first on PATH.
lib-linux64: $(BUILD_STAMP)
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(CARGO) zigbuild --quiet --release $(FMU_CRATES) --target $(ZIG_TARGET)

mingw:
	@$(call need-apt,$(MINGW_CC),gcc-mingw-w64-x86-64-win32)

lib-win64: mingw
	@rustup target list --installed | grep -qx $(WIN64_TARGET) || rustup target add $(WIN64_TARGET)
	$(CARGO) build --quiet --release $(FMU_CRATES) --target $(WIN64_TARGET)

check-binaries: fmus $(VENV_STAMP) $(if $(AARCH64),aarch64-tools)
	FMU_DIR=$(FMU_DIR) FMU3_DIR=$(FMU3_DIR) PLATFORMS="$(PLATFORMS)" PLATFORMS3="$(PLATFORMS3)" \
	  $(VENV_PY) -m pytest tests/platforms -q -s

$(SCENARIO): tests/platforms/scenario.c $(VENV_STAMP)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

$(SCENARIO_EXE): tests/platforms/scenario.c $(VENV_STAMP) | mingw
	@mkdir -p $(dir $@)
	$(MINGW_CC) $(MINGW_CFLAGS) -I"$(FMI_HEADERS)" -o $@ $<

# Test only, beside the driver, never in an FMU (tests/platforms/bcryptprimitives.c says why).
$(SHIM_DLL): tests/platforms/bcryptprimitives.c | mingw
	@mkdir -p $(dir $@)
	$(MINGW_CC) $(MINGW_CFLAGS) -shared -o $@ $< -ladvapi32

# The paper's scenario as the Rust has it (Scenario::paper), for the driver: it writes it nowhere.
PAPER_SCENARIO := target/c/paper-scenario.txt

test-win64: fmus $(SCENARIO) $(SCENARIO_EXE) $(SHIM_DLL)
	@$(call need-apt,$(WINE),wine64)
	target/release/fmu-package --scenario > $(PAPER_SCENARIO)
	$(SCENARIO) run $(FMU_DIR) linux64 target/c/scenario-linux64.bin $(PAPER_SCENARIO)
	$(WINE_ENV) $(WINE) $(SCENARIO_EXE) run $(FMU_DIR) win64 target/c/scenario-win64.bin $(PAPER_SCENARIO)
	$(SCENARIO) compare target/c/scenario-linux64.bin target/c/scenario-win64.bin $(SCENARIO_TOL)

test-platforms: check-binaries $(if $(filter win64,$(PLATFORMS)),test-win64)

test: test-platforms

.PHONY: print-platforms
# The platforms this make builds for (for the tests of pairs made by `make robot-fmus`).
print-platforms:
	@echo $(PLATFORMS)
