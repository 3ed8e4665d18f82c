# The robot API in C (eka_robot_*), tested as its users build it: against the library installed
# by `make install` into a private prefix, through pkg-config. Included by the top-level
# Makefile (which defines CC, CXX, VALGRIND, valgrind-installed and pkg-config-tool).
#
#   make test-robot-c   tests/c/robot_c_driver.c on the shipped Panda, built as C99 and as C++17
#                       and run natively, built with AddressSanitizer and UBSan and run, and run
#                       under valgrind (no error, no byte definitely or indirectly lost)

ROBOT_C_DIR    := target/robot-capi
ROBOT_C_PREFIX := $(abspath $(ROBOT_C_DIR)/prefix)
ROBOT_C_ARGS   := packaging/robots/panda.urdf panda_hand_tcp
# What a user of the installed library compiles with; the rpath finds it where it was installed.
ROBOT_C_PKG     = $$(PKG_CONFIG_PATH=$(ROBOT_C_PREFIX)/lib/pkgconfig pkg-config --cflags --libs ekf_allocator) \
                  -Wl,-rpath,$(ROBOT_C_PREFIX)/lib -lpthread -lm
ROBOT_C_WARN   := -Wall -Wextra -Werror -pedantic -Itests/c

.PHONY: test-robot-c robot-c-installed

robot-c-installed: lib | pkg-config-tool
	@$(MAKE) --no-print-directory install PREFIX=$(ROBOT_C_PREFIX) >/dev/null

test-robot-c: robot-c-installed valgrind-installed
	@mkdir -p $(ROBOT_C_DIR)
	$(CC) -std=c99 $(ROBOT_C_WARN) -o $(ROBOT_C_DIR)/driver tests/c/robot_c_driver.c $(ROBOT_C_PKG)
	$(CXX) -x c++ -std=c++17 $(ROBOT_C_WARN) -o $(ROBOT_C_DIR)/driver_cxx tests/c/robot_c_driver.c -x none $(ROBOT_C_PKG)
	$(CC) -std=c99 -g -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all \
	  $(ROBOT_C_WARN) -o $(ROBOT_C_DIR)/driver_asan tests/c/robot_c_driver.c $(ROBOT_C_PKG)
	$(ROBOT_C_DIR)/driver $(ROBOT_C_ARGS)
	$(ROBOT_C_DIR)/driver_cxx $(ROBOT_C_ARGS)
	ASAN_OPTIONS=detect_leaks=1 $(ROBOT_C_DIR)/driver_asan $(ROBOT_C_ARGS)
	$(VALGRIND) $(ROBOT_C_DIR)/driver $(ROBOT_C_ARGS) 0.5

test: test-robot-c
