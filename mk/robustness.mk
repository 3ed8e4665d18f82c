# Robustness: the packaged FMUs driven through their C ABI by tests/fmu_abi.rs (misuse in every
# state, bad arguments, rollback, threads, a state-machine fuzzer, the allocator in closed loop
# under stress; the exports' and the test's own signatures and types against the standard's FMI
# 2.0 headers), and the same binaries under valgrind. Included by the top-level Makefile.
#
#   make test-robust      the ABI suite, 4.4e5 fuzzed sequences (1e5 and more on each robot library) (FUZZ_SEQUENCES, FUZZ_SEED to change)
#   make memcheck-robust  LEAK_CYCLES (1e4) full cycles + 2000 fuzzed sequences under valgrind:
#                         zero bytes definitely/indirectly lost, no invalid access
#   make robustness-totals  both, and the totals they print (docs/robustness.md quotes them)

ABI_LOGGER     := target/c/libabi_logger.so
FUZZ_SEQUENCES ?= 440000
FUZZ_SEED      ?= 1
LEAK_CYCLES    ?= 10000
MEMCHECK_FUZZ  ?= 2000
ROBUST_ENV      = FMU_DIR=$(FMU_DIR) ABI_LOGGER=$(ABI_LOGGER)

.PHONY: abi-logger test-robust memcheck-robust robustness-totals

$(ABI_LOGGER): tests/c/abi_logger.c $(VENV_STAMP)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Wall -Wextra -Werror -pedantic -I"$(FMI_HEADERS)" -shared -fPIC -o $@ $<

abi-logger: $(ABI_LOGGER)

# --release: the profile `make fmus` already built, so only the test itself is compiled. Its
# module headers compiles tests/c/fmi2_signatures.c and fmi2_layout.c with $(CC) against
# FMI_HEADERS.
test-robust: fmus $(ABI_LOGGER) $(VENV_STAMP)
	$(ROBUST_ENV) FUZZ_SEQUENCES=$(FUZZ_SEQUENCES) FUZZ_SEED=$(FUZZ_SEED) \
	  FMI_HEADERS="$(FMI_HEADERS)" CC="$(CC)" \
	  $(CARGO) test --release --test fmu_abi -- --ignored --test-threads=2

# One test binary under valgrind: the leak cycles, then a shorter fuzz run (every path of the
# fuzzer, at valgrind's speed).
memcheck-robust: fmus $(ABI_LOGGER)
	$(CARGO) test --release --test fmu_abi --no-run
	@set -e; bin=$$($(CARGO) test --release --test fmu_abi --no-run --message-format=json 2>/dev/null \
	  | sed -n 's/.*"executable":"\([^"]*fmu_abi[^"]*\)".*/\1/p' | tail -1); \
	for t in leak_cycles fuzz_call_sequences; do \
	  $(ROBUST_ENV) LEAK_CYCLES=$(LEAK_CYCLES) FUZZ_SEQUENCES=$(MEMCHECK_FUZZ) \
	  valgrind -q --leak-check=full --show-possibly-lost=no --errors-for-leak-kinds=definite,indirect --error-exitcode=9 \
	    --suppressions=tests/valgrind/glibc-dlopen.supp \
	    $$bin --ignored --exact $$t --test-threads=1; done

robustness-totals:
	rm -f target/robustness-totals.txt
	$(MAKE) --no-print-directory test-robust memcheck-robust ROBUST_ENV='$(ROBUST_ENV) ROBUSTNESS_TOTALS=$(CURDIR)/target/robustness-totals.txt'
	@cat target/robustness-totals.txt

test: test-robust
