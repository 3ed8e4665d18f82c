# Benchmarks (not part of `make test`: they take minutes; `cargo test` runs a smoke run of the
# quality harness instead).
#
#   make bench          cargo bench (allocate per method and n; fmi2DoStep; the 62 s scenario),
#                       then the cost-against-n plot and fitted exponents into out/
#   make bench-quality  the quality harness on both cores (QUALITY_CASES per method, default
#                       10000), its table written into docs/benchmarks.md and README.md

BENCH_OUT     ?= out
QUALITY_CASES ?= 10000
QUALITY_ARGS  ?=
# The project venv (make venv, from the Python fragment) has matplotlib; else python3, which
# writes the CSV and the exponents without the PNG if it lacks matplotlib.
BENCH_PYTHON  ?= $(if $(wildcard .venv/bin/python),.venv/bin/python,python3)

.PHONY: bench bench-quality

bench:
	@mkdir -p $(BENCH_OUT)
	$(CARGO) bench --bench allocate | tee $(BENCH_OUT)/bench-allocate.txt
	$(CARGO) bench --bench fmu | tee $(BENCH_OUT)/bench-fmu.txt
	$(BENCH_PYTHON) scripts/bench_plot.py $(BENCH_OUT)/bench-allocate.txt --out $(BENCH_OUT)

bench-quality:
	$(CARGO) run --release --bin bench-quality -- --cases $(QUALITY_CASES) \
	  --markdown docs/benchmarks.md --markdown README.md $(QUALITY_ARGS)
