# BodyAtlas: `make run` (embedded default, no external services) and `make test`.
VENV    := .venv
PY      := $(VENV)/bin/python
PIP     := $(VENV)/bin/pip
LOCK    := backend/requirements.lock
STAMP   := $(VENV)/.installed-$(shell cat backend/pyproject.toml $(LOCK) | md5sum | cut -c1-8)
FRONT_SRC := $(shell find frontend/src -type f 2>/dev/null) frontend/index.html frontend/vite.config.ts frontend/tsconfig.json
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: install backend frontend warmup run test test-fast chromium clean audit lock lock-check compose-test api-types

install: backend frontend warmup

$(PY):
	python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip

# Every install is constrained by the lock (`make lock` refreshes it on purpose), so a new release
# upstream cannot change what a clean clone runs. torch first and pinned: 2.13.0 is the CPU build on
# this machine's disk (a plain `torch` would pull CUDA).
$(STAMP): backend/pyproject.toml $(LOCK) | $(PY)
	$(PIP) install -q -c $(LOCK) torch==2.13.0
	$(PIP) install -q -c $(LOCK) -e 'backend[worker,dev]'
	rm -f $(VENV)/.installed-* && touch $@

backend: $(STAMP)

frontend/node_modules/.stamp: frontend/package.json frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund
	touch $@

frontend/dist/index.html: frontend/node_modules/.stamp $(FRONT_SRC)
	cd frontend && npm run build

frontend: frontend/dist/index.html

# frontend/src/api/types.ts from the app's OpenAPI document (openapi-typescript); tests/unit/test_api_types.py
# fails while the committed file differs from a fresh generation.
api-types: $(STAMP) frontend/node_modules/.stamp
	mkdir -p var
	BODYATLAS_DATA_DIR=$$(mktemp -d) BODYATLAS_DEMO_ON_START=false $(PY) -c \
		"import json; from bodyatlas.api.app import create_app; print(json.dumps(create_app().openapi()))" > var/openapi.json
	cd frontend && npm run --silent api-types

# Builds Anny's caches and the template once per machine (about 3 minutes the first time).
warmup: $(STAMP)
	$(PY) -c "from bodyatlas.body.template import load_template; t = load_template(); print(f'template ready: {t.n_vertices} vertices')"

run: install
	$(VENV)/bin/bodyatlas serve --host $(HOST) --port $(PORT)

chromium:
	@command -v chromium >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq chromium)

# Two test processes, a file each at a time (a module's services and their order stay together), one
# thread each: two processes of two OpenMP/BLAS/numba/torch threads on two cores spin against each other
# (UMAP's test took 451 s instead of 12 s that way).
TEST_PROCESSES ?= 2
TEST_THREADS ?= 1
test: install chromium
	OMP_NUM_THREADS=$(TEST_THREADS) OPENBLAS_NUM_THREADS=$(TEST_THREADS) MKL_NUM_THREADS=$(TEST_THREADS) \
	NUMBA_NUM_THREADS=$(TEST_THREADS) $(VENV)/bin/pytest -n $(TEST_PROCESSES) --dist loadfile

# Known vulnerabilities of the locked dependencies. Exit 2 (and says so) when the vulnerability
# service could not audit every package: that is not a pass.
audit: $(STAMP)
	$(PY) .ci/audit.py

# The lock matches pyproject.toml (every requirement pinned inside its range) and installed as written.
lock-check: $(STAMP)
	$(PY) .ci/check_lock.py

# Refreshes the lock on purpose: the newest releases pyproject.toml admits, resolved in a fresh venv.
lock:
	rm -rf .venv-lock && python3 -m venv .venv-lock
	.venv-lock/bin/pip install -q --upgrade pip
	.venv-lock/bin/pip install -q torch==2.13.0
	.venv-lock/bin/pip install -q -e 'backend[worker,dev]'
	.venv-lock/bin/pip freeze --exclude-editable | grep -v '^-e' > $(LOCK)
	rm -rf .venv-lock
	@echo "lock: $(LOCK) refreshed; run make test before committing it"

clean:
	rm -rf frontend/dist var test-artifacts

# The compose stack for real (needs a Docker engine): build the images, up, the pipeline through the API,
# a worker killed mid-fit, down + up, worker=2 (ops/compose_test.sh says how to get an engine here).
compose-test:
	ops/compose_test.sh
