# Benchmarks (not part of `make test`: they take minutes; `cargo test` runs a smoke run of the
# quality harness instead).
#
#   make bench          cargo bench (allocate per method and n; fmi2DoStep; the 62 s scenario),
#                       then the cost-against-n plot and fitted exponents into out/
#   make bench-quality  the quality harness on both cores (QUALITY_CASES per method, default
#                       10000), its table written into docs/benchmarks.md and README.md;
#                       with BENCH_SCHEDULER=tcp://host:port (or STUDY_SCHEDULER) set, on that
#                       Dask cluster instead, in chunks of cases (scripts/bench_quality_dask.py;
#                       the workers need this repository, built, at the same path)

BENCH_OUT     ?= out
QUALITY_CASES ?= 10000
QUALITY_ARGS  ?=
BENCH_SCHEDULER ?= $(STUDY_SCHEDULER)
# The project venv (make venv, from the Python fragment) has matplotlib; else python3, which
# writes the CSV and the exponents without the PNG if it lacks matplotlib.
BENCH_PYTHON  ?= $(if $(wildcard .venv/bin/python),.venv/bin/python,python3)

.PHONY: bench bench-quality

bench:
	@mkdir -p $(BENCH_OUT)
	$(CARGO) bench --bench allocate | tee $(BENCH_OUT)/bench-allocate.txt
	$(CARGO) bench --bench fmu | tee $(BENCH_OUT)/bench-fmu.txt
	$(BENCH_PYTHON) scripts/bench_plot.py $(BENCH_OUT)/bench-allocate.txt --out $(BENCH_OUT)

ifeq ($(strip $(BENCH_SCHEDULER)),)
bench-quality:
	$(CARGO) run --release --bin bench-quality -- --cases $(QUALITY_CASES) \
	  --markdown docs/benchmarks.md --markdown README.md $(QUALITY_ARGS)
else
bench-quality: $(VENV_STAMP)
	$(CARGO) build --release --bin bench-quality
	$(VENV_PY) scripts/bench_quality_dask.py --scheduler $(BENCH_SCHEDULER) \
	  --cases $(QUALITY_CASES) --markdown docs/benchmarks.md --markdown README.md $(QUALITY_ARGS)
endif
