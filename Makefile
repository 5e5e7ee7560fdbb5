# Two commands do all the set-up: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)
PYTEST_ARGS ?=

.PHONY: demo test test-slow test-explore test-postgres lint bench bench-mavlink bench-api soak install system-deps clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	$(VENV)/bin/gcqap-mission warmup
	rm -f $(VENV)/.installed-*
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/gcqap-mission demo

# Debian packages the tests use for real: PostgreSQL's server (the store's tests start their own)
# and Chromium (the console's browser tests). Installed with apt where missing; where apt is not
# available the tests that need them skip and say why.
system-deps:
	@missing=""; \
	ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || missing="$$missing postgresql"; \
	command -v chromium >/dev/null 2>&1 || missing="$$missing chromium"; \
	if [ -n "$$missing" ]; then \
		if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
			echo "installing with apt:$$missing"; \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
		else \
			echo "not installed (no apt-get as root):$$missing; the tests that need them skip"; \
		fi; \
	fi

test: $(STAMP) system-deps
	$(PY) -m pytest $(PYTEST_ARGS)

# The property tests with fresh random examples on every run (make test repeats the same ones).
test-explore: $(STAMP)
	GCQAP_HYPOTHESIS_PROFILE=explore $(PY) -m pytest $(PYTEST_ARGS) $$(grep -rl "from hypothesis" tests --include="test_*.py")

test-slow: $(STAMP)
	$(PY) -m pytest -m slow $(PYTEST_ARGS)

# The store, migration and API tests against a real PostgreSQL server that the tests start.
test-postgres: $(STAMP)
	@if ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then \
		command -v apt-get >/dev/null || { echo "no apt-get: install PostgreSQL's server binaries"; exit 1; }; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql; \
	fi
	POSTGRES_TESTS=required $(PY) -m pytest tests/api/test_api_databases.py -v $(PYTEST_ARGS)

# Markdown is left out of the format check: ruff would reflow the aligned examples in the docs.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check --extend-exclude '*.md' .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

bench: $(STAMP)
	$(VENV)/bin/gcqap-mission bench

bench-mavlink: $(STAMP)
	$(PY) -m sim_vehicle.bench vehicles
	$(PY) -m sim_vehicle.bench uploads

bench-api: $(STAMP)
	$(PY) -m api.bench_health

# The reliability and security campaign (tests/soak, docs/RELIABILITY.md): loopback only, stops by
# itself (28 min in the last measured run); `make soak SOAK_ARGS=--quick` runs every part in seconds.
SOAK_ARGS ?=
soak: $(STAMP)
	$(PY) -m tests.soak $(SOAK_ARGS)

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
