# Benchmarks (not part of `make test`: they take minutes; `cargo test` runs a smoke run of the
# quality harness instead).
#
#   make bench          bench-step, then cargo bench (allocate per method and n; fmi2DoStep; the
#                       62 s scenario), then the cost-against-n plot and fitted exponents into out/
#   make bench-step     in one run: the bare EKF step (allocate, ekf2 generic n = 3) and one
#                       EkfAllocator step through the packaged FMU's C ABI (tests/c/bench_step.c: one
#                       fmi2SetReal, fmi2DoStep, one fmi2GetReal; median of 3 x 200000 steps), and
#                       their difference, the cost of the FMI frame
#   make bench-eka-fmu  eka-fmu robot on the shipped Panda, and fmi2Instantiate of its pair from
#                       resources/, cold and warm (scripts/bench_eka_fmu.py)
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

.PHONY: bench bench-step bench-quality bench-eka-fmu

# eka-fmu on the shipped Panda and fmi2Instantiate of its pair, cold and warm
# (scripts/bench_eka_fmu.py); the table written into docs/benchmarks.md.
bench-eka-fmu: fmus $(VENV_STAMP)
	$(VENV_PY) scripts/bench_eka_fmu.py --runs 20 --markdown docs/benchmarks.md

BENCH_STEP       := target/c/bench_step
BENCH_STEP_STEPS ?= 200000
BENCH_STEP_RUNS  ?= 3

# -O2: the loop of a master built for speed (the frame's cost is what is measured, not the C).
$(BENCH_STEP): tests/c/bench_step.c $(VENV_STAMP)
	@mkdir -p $(dir $@)
	$(CC) -std=c99 -O2 -g -Wall -Wextra -Werror -pedantic -I"$(FMI_HEADERS)" -o $@ $< -ldl

# The divan median of the bare step ("ekf2 generic 3 ... | median | ..."), in µs, then the FMU
# step's; both printed with their difference. Nothing is asserted: this measures.
bench-step: fmus $(BENCH_STEP)
	@mkdir -p $(BENCH_OUT)
	$(CARGO) bench --bench allocate -- 'ekf2::generic::3$$' | tee $(BENCH_OUT)/bench-step-ekf.txt
	@md=$(FMU_DIR)/EkfAllocator/modelDescription.xml; \
	  guid=$$(sed -n 's/.* guid="\([^"]*\)".*/\1/p' $$md | head -1); \
	  h=$$(sed -n 's/.*<DefaultExperiment.* stepSize="\([^"]*\)".*/\1/p' $$md | head -1); \
	  vr() { sed -n "s/.*<ScalarVariable name=\"$$1\" valueReference=\"\([0-9]*\)\".*/\1/p" $$md; }; \
	  in0=$$(vr 'y_ref\[1\]'); out0=$$(vr 'tau\[1\]'); \
	  echo "$(BENCH_STEP) $(FMU_DIR)/EkfAllocator/binaries/linux64/EkfAllocator.so $$guid $$in0 $$out0 $$h $(BENCH_STEP_STEPS) $(BENCH_STEP_RUNS)"; \
	  $(BENCH_STEP) $(FMU_DIR)/EkfAllocator/binaries/linux64/EkfAllocator.so "$$guid" "$$in0" "$$out0" "$$h" \
	    $(BENCH_STEP_STEPS) $(BENCH_STEP_RUNS) > $(BENCH_OUT)/bench-step-fmu.txt; \
	  s=$$?; cat $(BENCH_OUT)/bench-step-fmu.txt; exit $$s
	@awk -F'│' '/─ 3 /{ split($$3, m, " "); bare = m[1] / (m[2] == "ns" ? 1000 : 1) } \
	  END { printf "%.3f\n", bare }' $(BENCH_OUT)/bench-step-ekf.txt > $(BENCH_OUT)/bench-step-bare.txt
	@bare=$$(cat $(BENCH_OUT)/bench-step-bare.txt); \
	  fmu=$$(sed -n 's/^fmu_step_us //p' $(BENCH_OUT)/bench-step-fmu.txt); \
	  awk -v b=$$bare -v f=$$fmu 'BEGIN { \
	    printf "bare EKF step (allocate ekf2 n=3, median): %.3f us\n", b; \
	    printf "EkfAllocator step via the C ABI (median):  %.3f us\n", f; \
	    printf "the FMI frame (difference):                %.3f us\n", f - b }' \
	  | tee $(BENCH_OUT)/bench-step.txt

bench: bench-step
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
