# Two commands set a fresh machine up: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean system-deps aot

# Debian packages: the Vulkan CPU driver lets the Rerun viewer render recordings to PNG
# headlessly (f16-gcs snapshot); docker-compose validates docker/compose.yaml in the tests
# (no daemon needed). Installed when missing and we may (root with apt-get); without them
# everything else works, snapshot says what is missing and those tests fail.
APT_PACKAGES := mesa-vulkan-drivers libvulkan1 docker-compose

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

system-deps:
	@if command -v dpkg >/dev/null && ! dpkg -s $(APT_PACKAGES) >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      --no-install-recommends $(APT_PACKAGES)) >/dev/null \
	      || echo "warning: could not install $(APT_PACKAGES) (snapshot rendering off)"; \
	  else echo "note: install $(APT_PACKAGES) for headless snapshots (needs root)"; fi; \
	fi

# The ahead-of-time build of the single-flight path (gcs_tools/flight/aot): ~30-60 s of CPU
# with gcc (~3 min from a cold numba cache: the trim it sets up compiles what the tests compile
# anyway); a no-op when current; without a C compiler simulate keeps numba's JIT (same bytes).
aot: $(STAMP)
	$(BIN)/python -m gcs_tools.flight.aot.build || echo "warning: no ahead-of-time build (simulate uses numba's JIT)"

demo: $(STAMP) system-deps aot
	$(BIN)/python -m gcs_tools.flight.demo --out out/demo

test: $(STAMP) system-deps aot
	$(BIN)/ruff check sitl autopilot gcs_tools tests benchmarks
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check sitl autopilot gcs_tools tests benchmarks
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_plant.py

clean:
	rm -rf out .pytest_cache
