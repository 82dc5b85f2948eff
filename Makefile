# The two commands a fresh machine needs: `make up` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Reachy Mini's daemon (the vendor's own, the Reachy bridge's simulated robot) in an environment of its own:
# its package brings about thirty dependencies sar does not use (services/reachy_bridge/simulator/daemon.py)
REACHY_VENV := .venv-reachy
REACHY_STAMP := $(REACHY_VENV)/.installed
REACHY_DAEMON := reachy-mini>=1.13,<1.14

.PHONY: up test test-fast fuzz lint bench clean

# The Debian packages the install and the tests need, one line per reason. `system-deps` installs the missing
# ones (as root; it checks with dpkg first, so it costs nothing once they are there).
SYSTEM_PACKAGES := \
	libcairo2-dev libgirepository1.0-dev pkg-config \
	gir1.2-gst-plugins-base-1.0 gstreamer1.0-plugins-base gstreamer1.0-plugins-good \
	espeak-ng \
	chromium
# ^ PyGObject's build (under reachy-mini, the Reachy Mini daemon); the daemon's GStreamer, which checks an
#   uploaded sound (a WAV needs -good's wavparse); the Reachy bridge's speech, made on the host; the
#   console's browser tests (Debian's chromium, driven by playwright, which never downloads a browser)

.PHONY: system-deps
system-deps:
	@missing=$$(for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
		if [ "$$(id -u)" != 0 ]; then \
			echo "missing Debian packages:" $$missing "- run 'make system-deps' as root"; exit 1; \
		fi; \
		apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $$missing; \
	fi

$(REACHY_STAMP): Makefile | system-deps
	test -x $(REACHY_VENV)/bin/python || $(PY) -m venv $(REACHY_VENV)
	$(REACHY_VENV)/bin/python -m pip install -q --upgrade pip
	$(REACHY_VENV)/bin/python -m pip install -q '$(REACHY_DAEMON)'
	touch $(REACHY_STAMP)

$(STAMP): pyproject.toml $(REACHY_STAMP) | system-deps
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,bench]'
# An editable install leaves the project's bytecode to the first import, and with
# PYTHONDONTWRITEBYTECODE set every process would compile it again: compile it once here.
	$(BIN)/python -m compileall -q sar services shared hddl
	touch $(STAMP)

up: $(STAMP)
	$(BIN)/sar up

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Bytecode is written even where the environment says not to: else every run compiles the project and
# pytest rewrites every test module again (~13 s on the 2-core test machine).
# Both run in parallel workers (pytest-xdist), two per core: most tests wait on the processes and sockets
# they start, so a serial run keeps one core only 45% busy. --dist loadfile keeps each file in one worker,
# so a module's router and services start once. docs/testing.md has the rules a test must keep for this.
WORKERS ?= $(shell echo $$(( $$(nproc 2>/dev/null || echo 2) * 2 )))
PYTEST := PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest
# Tests marked serial hold the wall clock to milliseconds (the compare harness): they run after the
# workers, one at a time, with the cores to themselves. pytest's exit 5 is "none selected".
define run_tests
	$(PYTEST) -n $(WORKERS) --dist loadfile -m "not serial $(1)" $(2); parallel=$$?; \
	$(PYTEST) -m "serial $(1)" $(2); alone=$$?; [ $$alone = 5 ] && alone=0; \
	exit $$(( parallel || alone ))
endef

# --durations: the slowest tests are named at the end, so a run that grows says where.
test: lint
	$(call run_tests,,--durations=15)

# The quick tier: everything but the tests marked slow (the IPC 2020 sweeps, the compare harness, sar up,
# the original's models plan by plan, the long fuzz runs, load sweeps), soak and browser (the console in
# Chromium, its 1-minute load test); hypothesis's "fast" profile (tests/conftest.py): a quarter of the examples.
# The serial tests are the compare harness's, which this tier leaves out: one pytest run, no second
# collection.
test-fast: lint
	$(PYTEST) -n $(WORKERS) --dist loadfile -m "not serial and not slow and not soak and not browser" \
		--hypothesis-profile=fast

# The long fuzz runs with five times make test's examples: 5,000 per test (tests/fuzzing.py).
fuzz: $(STAMP)
	SAR_FUZZ_EXAMPLES=5000 $(PYTEST) -n $(WORKERS) -m fuzz

bench: $(STAMP)
	$(BIN)/python benchmarks/ipc.py

.PHONY: bench-report
bench-report: $(STAMP)  # docs/benchmarks.md from benchmarks/results/*.md
	$(BIN)/python benchmarks/report.py

clean:
	rm -rf $(VENV) $(REACHY_VENV) .pytest_cache .ruff_cache
