# The two commands: `make demo` and `make test`. Each creates .venv when missing.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-python test-c bench bench-c bench-memory bench-speed bench-live bench-fusion fuzz clean chromium
.PHONY: bench-readers

# The first run installs for about a minute: say so, step by step, instead of staying silent.
$(STAMP): pyproject.toml
	@echo "ecompass: setting up $(VENV) (first run, or pyproject.toml changed)"
	@test -x $(PY) || { echo "  creating the virtual environment $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); }
	@echo "  upgrading pip"
	@$(PY) -m pip install --quiet --upgrade pip
	@echo "  installing ecompass and its dependencies (numpy, scipy, pyarrow, ...: about a minute)"
	@$(PY) -m pip install --quiet -e '.[all,test]'
	@touch $(STAMP)
	@echo "ecompass: $(VENV) is ready"

demo: $(STAMP)
	$(VENV)/bin/ecompass demo --out build/demo

# Debian's chromium for the browser tests (driven by playwright; no browser download).
# Installed as root only when missing; otherwise those tests skip and say why.
chromium:
	@test -x /usr/bin/chromium || { test "$$(id -u)" = 0 && apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium > /dev/null; } || \
	  echo "note: /usr/bin/chromium is missing and cannot be installed (not root): the browser tests will skip"

test: $(STAMP) chromium
	$(PY) -m pytest
	$(MAKE) test-c

# The C library: configure, build and run its test vectors (prints "N passed, M failed").
test-c:
	cmake -S c -B build/c -DCMAKE_BUILD_TYPE=Release > /dev/null
	cmake --build build/c > /dev/null
	build/c/ecompass_tests c/tests/vectors.csv
	build/c/ecompass_tests_fast c/tests/vectors.csv

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]'
	$(PY) bench/accuracy.py

# Heading under motion on BROAD: ecompass fused against VQF, imufusion and the per-sample heading.
bench-fusion: $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]'
	$(PY) bench/fusion.py

# Peak memory of the fit against the sample count (tracemalloc).
bench-memory: $(STAMP)
	$(PY) bench/memory.py

# Speed: each figure beside its reference from the same run, as ratios, at 1e4..1e7 samples.
bench-speed: $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]'
	$(PY) bench/speed.py

# ecompass live at 1 kHz: sample-to-screen latency, refit time, 10 minutes over UDP (lost samples, CPU, memory).
bench-live: $(STAMP)
	$(PY) bench/live.py

# Reader times beside pandas, polars, pyarrow and each log format's own library, as ratios.
bench-readers: $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]'
	$(PY) bench/readers.py

# Instructions per heading update of the C library, under valgrind --tool=callgrind.
bench-c:
	$(PYTHON) bench/c_instructions.py

# Coverage-guided fuzzing (atheris) of the calibration loader and each reader, FUZZ_SECONDS each.
# A crash stops the run and leaves the input in build/fuzz/crash-TARGET-*.
FUZZ_SECONDS ?= 60
FUZZ_TARGETS ?= calfile csv txt npy parquet ulg bin bag
fuzz: $(STAMP)
	$(PY) -m pip install --quiet -e '.[fuzz]'
	@for t in $(FUZZ_TARGETS); do \
		echo "fuzz: $$t for $(FUZZ_SECONDS) s"; \
		$(PY) fuzz/fuzz_inputs.py $$t -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 2>&1 \
			| grep -E "^(stat::number_of_executed_units|stat::new_units_added|==|Traceback|[A-Za-z]*Error)" || exit 1; \
		test -z "$$(ls build/fuzz/crash-$$t-* 2>/dev/null)" || { echo "fuzz: $$t crashed, see build/fuzz/crash-$$t-*"; exit 1; }; \
	done

clean:
	rm -rf build .pytest_cache
