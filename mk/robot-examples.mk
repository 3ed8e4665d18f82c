# The robot API as an outside user gets it: `make install` into a private prefix, then against
# that prefix only (its header, ekf_allocator.hpp, library, pkg-config file and CMake package):
#
#   make test-robot-examples
#     - examples/robot (panda_loop.c in C99, panda_loop.cpp in C++17 over ekf_allocator.hpp)
#       built with CMake's find_package(ekf_allocator) and with pkg-config, the four programs
#       run on the Panda (2 s, 2000 samples): their stdout must be byte-identical;
#     - the C++ example of docs/robot-api.md (its first ```cpp block) built and run;
#     - tests/c/robot_driver.cpp (the C++ wrapper's driver) run natively, under valgrind
#       (VALGRIND, 0 errors, nothing definitely or indirectly lost) and built with
#       -fsanitize=address,undefined (leak detection on).
#
# Everything goes into target/robot-examples/ (remade each run); a step's own output is kept in
# a log there and printed only when it fails. cmake comes from Debian when missing.

ROBOT_EX_DIR     := target/robot-examples
ROBOT_EX_PREFIX  := $(abspath $(ROBOT_EX_DIR)/prefix)
ROBOT_EX_BUILD   := $(ROBOT_EX_DIR)/build
ROBOT_EX_PKG     := $(ROBOT_EX_DIR)/pkgconfig
ROBOT_EX_ARGS    := packaging/robots/panda.urdf panda_hand_tcp 2
ROBOT_EX_WARN    := -Wall -Wextra -Werror -pedantic
ROBOT_EX_SAN     := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
# The installed package's flags, and an rpath to its library (the prefix is no system directory).
ROBOT_EX_FLAGS    = $$(PKG_CONFIG_PATH=$(ROBOT_EX_PREFIX)/lib/pkgconfig pkg-config --cflags --libs \
                     ekf_allocator) -Wl,-rpath,$(ROBOT_EX_PREFIX)/lib
# $(call robot_ex_quiet,<log name>,<command>): the command's output into the log, shown on failure.
robot_ex_quiet    = { $(2); } > $(ROBOT_EX_DIR)/$(1).log 2>&1 || { cat $(ROBOT_EX_DIR)/$(1).log; \
                     echo "$(1) failed (log: $(ROBOT_EX_DIR)/$(1).log)" >&2; exit 1; }

.PHONY: test-robot-examples cmake-installed

test: test-robot-examples

cmake-installed:
	@command -v cmake >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	  DEBCONF_NOWARNINGS=yes apt-get install -y -qq cmake >/dev/null; }

test-robot-examples: valgrind-installed pkg-config-tool cmake-installed
	@rm -rf $(ROBOT_EX_DIR) && mkdir -p $(ROBOT_EX_PKG)
	@$(call robot_ex_quiet,install,$(MAKE) --no-print-directory install PREFIX=$(ROBOT_EX_PREFIX))
	@echo "installed into $(ROBOT_EX_PREFIX)"
	@$(call robot_ex_quiet,cmake,cmake -S examples/robot -B $(ROBOT_EX_BUILD) \
	  -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=$(ROBOT_EX_PREFIX) && \
	  cmake --build $(ROBOT_EX_BUILD) --parallel 2)
	@$(call robot_ex_quiet,pkg-config,$(CC) -std=c99 -O2 $(ROBOT_EX_WARN) \
	  examples/robot/panda_loop.c $(ROBOT_EX_FLAGS) -lm -o $(ROBOT_EX_PKG)/panda_loop && \
	  $(CXX) -std=c++17 -O2 $(ROBOT_EX_WARN) examples/robot/panda_loop.cpp $(ROBOT_EX_FLAGS) \
	  -o $(ROBOT_EX_PKG)/panda_loop_cpp)
	@echo "built examples/robot with find_package (CMake) and with pkg-config"
	@set -e; for exe in $(ROBOT_EX_BUILD)/panda_loop $(ROBOT_EX_BUILD)/panda_loop_cpp \
	    $(ROBOT_EX_PKG)/panda_loop $(ROBOT_EX_PKG)/panda_loop_cpp; do \
	  $$exe $(ROBOT_EX_ARGS) > $$exe.out 2> $$exe.err || \
	    { cat $$exe.err; echo "$$exe failed" >&2; exit 1; }; \
	  cmp $(ROBOT_EX_BUILD)/panda_loop.out $$exe.out || { echo "$$exe.out differs" >&2; exit 1; }; \
	  cmp $(ROBOT_EX_BUILD)/panda_loop.err $$exe.err || { echo "$$exe.err differs" >&2; exit 1; }; \
	done; \
	echo "panda_loop $(ROBOT_EX_ARGS): C and C++, CMake and pkg-config: stdout byte-identical" \
	  "($$(wc -l < $(ROBOT_EX_BUILD)/panda_loop.out) samples)," \
	  "$$(cat $(ROBOT_EX_BUILD)/panda_loop.err)"
	@awk '/^```cpp$$/ { f = 1; next } /^```$$/ { if (f) exit } f' docs/robot-api.md \
	  > $(ROBOT_EX_DIR)/doc_example.cpp
	@$(call robot_ex_quiet,doc-example,$(CXX) -std=c++17 -O2 $(ROBOT_EX_WARN) \
	  $(ROBOT_EX_DIR)/doc_example.cpp $(ROBOT_EX_FLAGS) -o $(ROBOT_EX_DIR)/doc_example)
	@printf 'docs/robot-api.md example: '; $(ROBOT_EX_DIR)/doc_example
	@$(call robot_ex_quiet,driver,$(CXX) -std=c++17 -O1 -g $(ROBOT_EX_WARN) -pthread \
	  tests/c/robot_driver.cpp $(ROBOT_EX_FLAGS) -o $(ROBOT_EX_DIR)/robot_driver && \
	  $(CXX) -std=c++17 -O1 -g $(ROBOT_EX_WARN) $(ROBOT_EX_SAN) -pthread \
	  tests/c/robot_driver.cpp $(ROBOT_EX_FLAGS) -o $(ROBOT_EX_DIR)/robot_driver_asan)
	@printf 'robot_driver:           '; $(ROBOT_EX_DIR)/robot_driver packaging/robots/panda.urdf
	@printf 'robot_driver, valgrind: '; \
	  $(VALGRIND) $(ROBOT_EX_DIR)/robot_driver packaging/robots/panda.urdf
	@printf 'robot_driver, ASan:     '; ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  $(ROBOT_EX_DIR)/robot_driver_asan packaging/robots/panda.urdf
