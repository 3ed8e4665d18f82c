# FMI 3.0: every shipped model as an FMI 3.0 Co-Simulation FMU too (src/fmi3, one cdylib per
# model in src/fmus3/<Id>, docs/fmi3.md), packaged into target/fmu3/<id>/ and target/fmu3/<id>.fmu
# beside the FMI 2.0 ones. Included by the top-level Makefile (-include mk/*.mk); `make fmus`
# builds these too (the prerequisite below).
#
#   make fmus3          the FMI 3.0 libraries for every platform of PLATFORMS (linux64 for glibc
#                       2.17 with cargo-zigbuild, win64 with mingw, as mk/platforms.mk builds the
#                       FMI 2.0 ones) and target/fmu3/*.fmu: binaries/x86_64-linux/<id>.so,
#                       binaries/x86_64-windows/<id>.dll
#   make test-fmi3      cargo test -p eka-fmi3 (the state machine, misuse in every state), the
#                       exports' signatures against fmpy's FMI 3.0 headers, and
#                       tests/python/test_fmi3.py (validate_fmu, the paper run bit for bit against
#                       FMI 2.0)
#   make test-c3        tests/c/fmi3_driver.c (C99, -Werror, against fmpy's FMI 3.0 headers) on
#                       every packaged FMI 3.0 FMU: all 75 exports, refusals, a run, a rollback
#   make memcheck-c3    the same under valgrind
#   make memcheck-fmi3  the layer's in-process tests (every state, 12,000 fuzzed calls, FMU
#                       states, threads) under valgrind: no invalid access, no byte lost

FMU3_DIR    := target/fmu3
# The FMI 3.0 libraries: the packages eka-*-fmi3, those of src/fmus3/<Id> and the two robot ones
# (lib names <Id>_fmi3: not <Id>, which the FMI 2.0 crates' libraries have in the same target
# directories; fmu-package --fmi3 renames them).
FMU3_CRATES := -p 'eka-*-fmi3'

.PHONY: fmus3 lib3-linux64 lib3-win64 lib3-aarch64-linux test-fmi3 test-fmi3-headers memcheck-fmi3 test-c3 memcheck-c3 test-fuzz3

DRIVER3 := target/c/fmi3_driver
# The FMI 3.0 FMUs: the registered models, and the clocked forms fmu-package --fmi3 adds.
MODELS3  = $(shell $(CARGO) run --quiet --release -p eka-tools --bin fmu-package -- --fmi3 --list | cut -d' ' -f1)

fmus: fmus3

lib3-linux64: $(BUILD_STAMP)
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(CARGO) zigbuild --quiet --release $(FMU3_CRATES) --target $(ZIG_TARGET)

# aarch64 Linux, for glibc 2.17 by cargo-zigbuild as linux64 (FMI 3.0 only).
lib3-aarch64-linux: $(BUILD_STAMP)
	@rustup target list --installed | grep -qx aarch64-unknown-linux-gnu || rustup target add aarch64-unknown-linux-gnu
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(CARGO) zigbuild --quiet --release $(FMU3_CRATES) --target aarch64-unknown-linux-gnu.2.17

lib3-win64: mingw
	@rustup target list --installed | grep -qx $(WIN64_TARGET) || rustup target add $(WIN64_TARGET)
	$(CARGO) build --quiet --release $(FMU3_CRATES) --target $(WIN64_TARGET)

fmus3: $(addprefix lib3-,$(PLATFORMS3))
	$(CARGO) run --quiet --release -p eka-tools --bin fmu-package -- --fmi3 \
	  $(addprefix --platform ,$(PLATFORMS3)) --out $(FMU3_DIR)

# The signature check compiles tests/c/fmi3_signatures.c against the venv's fmpy headers.
test-fmi3-headers: $(VENV_STAMP)
	$(CARGO) test -p eka-fmi3 --test signatures -- --ignored

test-fmi3: fmus test-fmi3-headers
	$(CARGO) test -p eka-fmi3
	FMU_DIR=$(FMU_DIR) FMU3_DIR=$(FMU3_DIR) $(VENV_PY) -m pytest -q tests/python/test_fmi3.py

$(DRIVER3): tests/c/fmi3_driver.c tests/c/check.h tests/c/xml_attr.h $(VENV_STAMP)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

# The registered models and the shipped robot pairs (mk/robots.mk writes them into FMU3_DIR too).
C_MODELS3 = $(MODELS3) $(foreach n,$(SHIPPED_ROBOT_NAMES),$(n)Allocator $(n)Arm)

test-c3: fmus $(DRIVER3)
	@set -e; for m in $(C_MODELS3); do $(DRIVER3) $(FMU3_DIR)/$$m $$m; done

memcheck-c3: fmus $(DRIVER3) valgrind-installed
	@set -e; for m in $(C_MODELS3); do $(VALGRIND) $(DRIVER3) $(FMU3_DIR)/$$m $$m; done

# cargo runs the test binary under valgrind (its runner), one test at a time.
memcheck-fmi3: valgrind-installed
	FMI3_FUZZ_SEQUENCES=2000 CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$(VALGRIND)" $(CARGO) test -p eka-fmi3 --lib -- --test-threads=1

# The packaged FMI 3.0 libraries, the robots' generic ones among them, under the state-machine
# fuzzer of tests/fmu3_fuzz.rs (FMI3_FUZZ_SEQUENCES, default 440,000: 1e5 and more on each robot
# library; FMI3_FUZZ_SEED).
test-fuzz3: fmus
	FMU3_DIR=$(FMU3_DIR) $(CARGO) test --release --test fmu3_fuzz -- --ignored --nocapture

test: test-fmi3 memcheck-fmi3 memcheck-c3 test-fuzz3

# aarch64 Linux under Debian's qemu-user: tests/c/fmi3_driver.c cross-compiled by
# gcc-aarch64-linux-gnu (both installed here when missing) runs every FMI 3.0 FMU's aarch64-linux
# library (its refusals, a run, a rollback), and the run's outputs equal the x86-64 library's to
# AARCH64_TOL (scripts/compare_runs.py); so do two closed loops (tests/c/fmi3_loop.c), below.
# Part of `make test` when AARCH64 is set.
DRIVER3_AARCH64 := target/c/aarch64/fmi3_driver
AARCH64_SYSROOT := /usr/aarch64-linux-gnu
# The single FMUs' runs and the loops' tip paths (m) to 1e-12 of their largest value; every
# value of the loops' rows (q, qd, y, tau) to AARCH64_LOOP_TOL: over the paper's 62 s from a
# singular start the two processors' runs part in the last bit at step 17 (cause not traced) and
# the difference grows to 1e-10 N.m in tau while the tip stays within 4.4e-13 m (docs/fmi3.md).
AARCH64_TOL      ?= 1e-12
AARCH64_LOOP_TOL ?= 1e-9
AARCH64_OUT     := target/c/aarch64/runs

.PHONY: aarch64-tools test-aarch64

aarch64-tools:
	@$(call need-apt,aarch64-linux-gnu-gcc,gcc-aarch64-linux-gnu)
	@$(call need-apt,qemu-aarch64,qemu-user)

$(DRIVER3_AARCH64): tests/c/fmi3_driver.c tests/c/check.h tests/c/xml_attr.h $(VENV_STAMP) | aarch64-tools
	@mkdir -p $(dir $@)
	aarch64-linux-gnu-gcc $(CFLAGS) -Wall -Wextra -Werror -pedantic -DFMI3_PLATFORM='"aarch64-linux"' \
	  -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

# Closed loops of FMI 3.0 pairs (tests/c/fmi3_loop.c), native and under qemu: the paper's
# scenario (62 s from the folded start, the stretched target until 31 s, then (0, 0)) and the
# shipped Panda to a pose target (2 s from its midpoints).
LOOP3         := target/c/fmi3_loop
LOOP3_AARCH64 := target/c/aarch64/fmi3_loop
PAPER_LOOP3    = $(FMU3_DIR)/EkfAllocator EkfAllocator $(FMU3_DIR)/PlanarArm PlanarArm 62 \
  $(AARCH64_OUT)/paper.$(1) 0,3.141592653589793,3.141592653589793 0:-1.2,0 31:0,0
PANDA_LOOP3    = $(FMU3_DIR)/PandaAllocator PandaAllocator $(FMU3_DIR)/PandaArm PandaArm 2 \
  $(AARCH64_OUT)/panda.$(1) - 0:0.4,0.1,0.5,0,1,0,0

$(LOOP3): tests/c/fmi3_loop.c tests/c/xml_attr.h $(VENV_STAMP)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

$(LOOP3_AARCH64): tests/c/fmi3_loop.c tests/c/xml_attr.h $(VENV_STAMP) | aarch64-tools
	@mkdir -p $(dir $@)
	aarch64-linux-gnu-gcc $(CFLAGS) -Wall -Wextra -Werror -pedantic -DFMI3_PLATFORM='"aarch64-linux"' \
	  -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

test-aarch64: fmus $(DRIVER3) $(DRIVER3_AARCH64) $(LOOP3) $(LOOP3_AARCH64)
	@mkdir -p $(AARCH64_OUT)
	@set -e; for m in $(C_MODELS3); do \
	  $(DRIVER3) $(FMU3_DIR)/$$m $$m $(AARCH64_OUT)/$$m.x86_64 > /dev/null; \
	  qemu-aarch64 -L $(AARCH64_SYSROOT) $(DRIVER3_AARCH64) $(FMU3_DIR)/$$m $$m $(AARCH64_OUT)/$$m.aarch64; \
	done
	$(LOOP3) $(call PAPER_LOOP3,x86_64)
	qemu-aarch64 -L $(AARCH64_SYSROOT) $(LOOP3_AARCH64) $(call PAPER_LOOP3,aarch64)
	$(LOOP3) $(call PANDA_LOOP3,x86_64)
	qemu-aarch64 -L $(AARCH64_SYSROOT) $(LOOP3_AARCH64) $(call PANDA_LOOP3,aarch64)
	$(VENV_PY) scripts/compare_runs.py --tol $(AARCH64_TOL) \
	  $(foreach m,$(C_MODELS3),$(AARCH64_OUT)/$(m).x86_64 $(AARCH64_OUT)/$(m).aarch64) \
	  $(foreach m,paper panda,$(AARCH64_OUT)/$(m).x86_64.y $(AARCH64_OUT)/$(m).aarch64.y)
	$(VENV_PY) scripts/compare_runs.py --tol $(AARCH64_LOOP_TOL) \
	  $(foreach m,paper panda,$(AARCH64_OUT)/$(m).x86_64 $(AARCH64_OUT)/$(m).aarch64)

test: $(if $(AARCH64),test-aarch64)
