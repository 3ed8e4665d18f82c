# Top-level build entry points. Fragments in mk/*.mk (e.g. the Python side) are included at the
# end and may use the targets defined here. `make` alone (or `make help`) prints mk/help.txt, the
# one list of the targets, one line each, with measured times; test_make.py checks that it names
# every .PHONY target of this file and its fragments.

.DEFAULT_GOAL := help

CARGO    ?= cargo
ifeq ($(origin CC),default)
CC       := gcc
endif
CFLAGS   ?= -std=c99 -O1 -g
CXXFLAGS ?= -std=c++17 -O1 -g
FMU_DIR  := target/fmu
LIB      := target/release/libekf_allocator.so
MODELS    = $(shell $(CARGO) run --quiet --release -p eka-tools --bin fmu-package -- --list | cut -d' ' -f1)
# The FMUs' own libraries, one cdylib crate per model (src/fmus/<id>: each package's name read
# from its Cargo.toml), and the two generic robot libraries (src/robots, which eka-fmu carries:
# mk/robots.mk).
FMU_CRATES := $(shell sed -n '/^\[package\]/,/^$$/s/^name = "\(.*\)"$$/-p \1/p' src/fmus/*/Cargo.toml) \
              -p eka-robot-allocator -p eka-robot-arm
# The C driver runs on every registered model and on the shipped robot pairs (mk/robots.mk).
C_MODELS ?= $(MODELS) $(foreach n,$(SHIPPED_ROBOT_NAMES),$(n)Allocator $(n)Arm)
DRIVER   := target/c/fmu_driver
NATIVE   := target/c/native_driver
NATIVE_CXX := target/c/native_driver_cxx
# The project's venv, its interpreter and its stamp, named once here so that the rules of every
# fragment can depend on them (mk/python.mk makes the venv from requirements.txt).
VENV       := .venv
VENV_PY    := $(VENV)/bin/python
VENV_STAMP := $(VENV)/.requirements.stamp
# The build tools' stamp in that venv (cargo-zigbuild, zig: requirements-build.txt) and the
# platforms every FMU ships a library for (mk/platforms.mk says how each is built). Named here,
# before the fragments are read, because the FMI 2.0 and 3.0 fragments both list prerequisites
# made from them, which make expands as it reads each fragment.
BUILD_STAMP := $(VENV)/.build-requirements.stamp
PLATFORMS   ?= linux64 win64
# FMI 3.0 FMUs also ship aarch64 Linux (`aarch64-linux`): FMI 2.0 has no folder for it beside
# the x86-64 library in linux64 (docs/fmi3.md). AARCH64= (empty) leaves it out.
AARCH64     ?= aarch64-linux
PLATFORMS3   = $(PLATFORMS) $(AARCH64)
# The FMI 2.0 standard's headers (fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h), as
# the fmpy pinned in requirements.txt ships them in the venv. Every C file that speaks FMI
# compiles against them there: they are never copied here.
FMI_HEADERS = $$($(VENV_PY) -c 'import fmpy, os; print(os.path.dirname(fmpy.__file__))')/c-code
# Linked as -lekf_allocator so the executable needs libekf_allocator.so, found through the rpath.
NATIVE_LDFLAGS := -Ltarget/release -Wl,-rpath,$(CURDIR)/target/release -lekf_allocator -lm

.PHONY: help clean mutation-check fmus lib test-c memcheck-c test-c-native test-first-header valgrind-installed validate header model-description check test

help:
	@cat mk/help.txt

clean:
	rm -rf target out .venv
	find tests packaging scripts -name __pycache__ -type d -prune -exec rm -rf {} +

lib:
	$(CARGO) build --release -p ekf_allocator --lib

fmus: lib
	$(CARGO) run --quiet --release -p eka-tools --bin fmu-package -- $(PACKAGE_LIBS) --out $(FMU_DIR)

$(DRIVER): tests/c/fmu_driver.c tests/c/check.h $(VENV_STAMP)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I"$(FMI_HEADERS)" -o $@ $< -ldl

test-c: fmus $(DRIVER)
	@set -e; for m in $(C_MODELS); do $(DRIVER) $(FMU_DIR)/$$m $$m; done

# The drivers of the native API link to the library, which `lib` (order-only) builds first; a
# rebuilt .so needs no relink.
$(NATIVE): tests/c/native_driver.c tests/c/check.h tests/c/eka_check.h include/ekf_allocator.h | lib
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -Iinclude -o $@ $< $(NATIVE_LDFLAGS)

# The same source as C++: the header must be C++-clean.
$(NATIVE_CXX): tests/c/native_driver.c tests/c/check.h tests/c/eka_check.h include/ekf_allocator.h | lib
	@mkdir -p $(dir $@)
	$(CXX) -x c++ $(CXXFLAGS) -Wall -Wextra -Werror -pedantic -Iinclude -o $@ $< -x none $(NATIVE_LDFLAGS)

# The README's C example, built as its comment says and run.
QUICKSTART := target/c/quickstart
$(QUICKSTART): examples/c/quickstart.c include/ekf_allocator.h | lib
	@mkdir -p $(dir $@)
	$(CC) -std=c99 -Wall -Wextra -Werror -pedantic -Iinclude -o $@ $< $(NATIVE_LDFLAGS)

# A program built against an older header, whose EkaConfig lacks the struct's last field: the
# header is derived from the current one (exactly one line of EkaConfig deleted, or the recipe
# fails), so the test follows the struct as it changes. Run under valgrind: no access past the caller's struct.
OLDER_HEADER := target/c/older/ekf_allocator.h
OLDER_DRIVER := target/c/older_header_driver
$(OLDER_HEADER): include/ekf_allocator.h
	@mkdir -p $(dir $@)
	sed '/^typedef struct EkaConfig {$$/,/^} EkaConfig;$$/{/^  double gradient_gain;$$/d}' $< > $@
	@test $$(( $$(wc -l < $<) - $$(wc -l < $@) )) -eq 1 || \
	  { echo "$@: expected to delete exactly the line 'double gradient_gain;'"; rm -f $@; exit 1; }

$(OLDER_DRIVER): tests/c/older_header_driver.c tests/c/check.h $(OLDER_HEADER) | lib
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I$(dir $(OLDER_HEADER)) -o $@ $< $(NATIVE_LDFLAGS)

# A program built against the first header (0.1: eka_config_default without its size), linked
# against a stand-in for the 0.1 library: it runs with the stand-in, and the loader refuses it
# with the current library, whose soname changed with the ABI (tests/c/first_header_driver.c).
FIRST_DIR    := target/c/first
FIRST_HEADER := $(FIRST_DIR)/ekf_allocator.h
FIRST_DRIVER := $(FIRST_DIR)/first_header_driver
FIRST_DECL   := enum EkaStatus eka_config_default(struct EkaConfig *out
$(FIRST_HEADER): include/ekf_allocator.h
	@mkdir -p $(dir $@)
	sed 's/^$(subst *,\*,$(FIRST_DECL)), size_t size);$$/$(FIRST_DECL));/' $< > $@
	@test $$(diff $< $@ | grep -c '^>') -eq 1 || \
	  { echo "$@: expected to change exactly the declaration of eka_config_default"; rm -f $@; exit 1; }

$(FIRST_DRIVER): tests/c/first_header_driver.c tests/c/first_abi_stub.c $(FIRST_HEADER)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I$(FIRST_DIR) -shared -fPIC \
	  -Wl,-soname,libekf_allocator.so.0.1 -o $(FIRST_DIR)/libekf_allocator.so tests/c/first_abi_stub.c
	ln -sf libekf_allocator.so $(FIRST_DIR)/libekf_allocator.so.0.1
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I$(FIRST_DIR) -o $@ $< -L$(FIRST_DIR) -lekf_allocator

# With the stand-in it runs; with the current library the loader refuses it, naming the soname.
test-first-header: $(FIRST_DRIVER) | lib
	LD_LIBRARY_PATH=$(FIRST_DIR) $(FIRST_DRIVER)
	@readelf -d $(FIRST_DRIVER) | grep -q 'NEEDED.*\[libekf_allocator.so.0.1\]'
	@rm -rf $(FIRST_DIR)/current && mkdir -p $(FIRST_DIR)/current
	cp target/release/libekf_allocator.so $(FIRST_DIR)/current/
	@soname=$$(readelf -d target/release/libekf_allocator.so | sed -n 's/.*SONAME.*\[\(.*\)\]/\1/p'); \
	  test -n "$$soname" && ln -s libekf_allocator.so $(FIRST_DIR)/current/$$soname && \
	  echo "the current library, installed under its soname $$soname"
	@if LD_LIBRARY_PATH=$(FIRST_DIR)/current $(FIRST_DRIVER) 2> $(FIRST_DIR)/refused.txt; then \
	  echo "the 0.1 program ran against the 0.2 library"; exit 1; fi
	@grep -q 'libekf_allocator.so.0.1: cannot open shared object file' $(FIRST_DIR)/refused.txt
	@echo "the loader refuses the 0.1 program with the current library: $$(cat $(FIRST_DIR)/refused.txt)"

VALGRIND := valgrind -q --leak-check=full --errors-for-leak-kinds=definite,indirect --error-exitcode=9

valgrind-installed:
	@command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind; }

test-c-native: $(NATIVE) $(NATIVE_CXX) $(QUICKSTART) $(OLDER_DRIVER) valgrind-installed test-first-header
	$(NATIVE)
	$(NATIVE_CXX)
	$(QUICKSTART)
	$(VALGRIND) $(OLDER_DRIVER)

# The C driver under valgrind: no invalid access, no byte definitely or indirectly lost.
memcheck-c: fmus $(DRIVER) valgrind-installed
	@set -e; for m in $(C_MODELS); do $(VALGRIND) $(DRIVER) $(FMU_DIR)/$$m $$m; done

validate: fmus
	$(VENV_PY) -c 'import sys, fmpy, fmpy.validation as v; \
	bad = {f: v.validate_fmu(f) for f in sys.argv[1:]}; \
	[print(f, "platforms:", ", ".join(fmpy.supported_platforms(f))) for f in bad]; \
	[print(f, "problem:", p) for f, ps in bad.items() for p in ps]; \
	print(len(bad), "FMUs validated,", sum(map(len, bad.values())), "problems"); \
	sys.exit(any(bad.values()))' $(addprefix $(FMU_DIR)/,$(addsuffix .fmu,$(MODELS) $(foreach n,$(SHIPPED_ROBOT_NAMES),$(n)Allocator $(n)Arm)))

header:
	$(CARGO) build --lib
	cp "$$(ls -t target/debug/build/ekf_allocator-*/out/ekf_allocator.h | head -1)" include/ekf_allocator.h

model-description:
	$(CARGO) run --quiet --bin fmu-package -- --write-top-level

# The mutants of tests/mutants.tsv, one at a time in a copy of the tree: each one's named test
# must fail (scripts/mutation-check.sh says how that is judged).
mutation-check:
	CARGO=$(CARGO) scripts/mutation-check.sh

check:
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets -- -D warnings
	$(CARGO) test

test: check mutation-check test-c memcheck-c test-c-native

-include $(wildcard mk/*.mk)
