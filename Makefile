# FaceEdit — one entry point for set-up, running and testing.
#   make run [IMAGE=photo.jpg]   create .venv if needed, install the face model, start the editor
#   make test                    create .venv if needed, run the whole test suite headless (Xvfb)
#   make fuzz                    the reader fuzz tests with random seeds and 40x their CI budget (~15 min)

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
SHARED ?= ../shared
MODEL_ARCHIVE ?= $(SHARED)/models/ict-facekit.tar.xz
TEST_MODEL := build/test-model/ict-facekit.npz
IMAGE ?=

.PHONY: install model run test fuzz bench wheel-check bundle clean

$(BIN)/.installed: pyproject.toml setup.py faceedit/_buffers.h faceedit/render/_kernels.c faceedit/fit/_kernels.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,bench]'
	touch $@

install: $(BIN)/.installed

# The user's face model (XDG data folder): from ../shared when it is there, else downloaded upstream.
model: install
	@$(BIN)/faceedit model info >/dev/null 2>&1 || \
	  if [ -f "$(MODEL_ARCHIVE)" ]; then $(BIN)/faceedit model install "$(MODEL_ARCHIVE)"; \
	  else $(BIN)/faceedit model install; fi

run: model
	$(BIN)/faceedit $(IMAGE)

# The tests compile their own model from the local archive (never a download); again when the
# start-up caches it stores change (precompute.CACHES_VERSION, atlas.ATLAS_VERSION).
$(TEST_MODEL): $(MODEL_ARCHIVE) faceedit/precompute.py faceedit/render/atlas.py | install
	@test -f "$(MODEL_ARCHIVE)" || { echo "error: face model archive $(MODEL_ARCHIVE) is missing"; exit 1; }
	$(BIN)/faceedit model install "$(MODEL_ARCHIVE)" --dest $@

# The glTF consumers the tests run (tests/js: Khronos validator, three.js, playwright-core; no
# browser download: Debian's chromium-headless-shell is used).
JS := tests/js
$(JS)/node_modules/.installed: $(JS)/package.json $(JS)/package-lock.json
	@command -v npm >/dev/null || { echo "error: npm not found: apt-get install nodejs npm chromium-headless-shell (see README)"; exit 1; }
	cd $(JS) && npm ci --no-audit --no-fund --loglevel=error
	touch $@

test: install $(TEST_MODEL) $(JS)/node_modules/.installed
	@command -v xvfb-run >/dev/null || { echo "error: xvfb-run not found: apt-get install xvfb xauth (see README)"; exit 1; }
	FACEEDIT_MODEL=$(CURDIR)/$(TEST_MODEL) FACEEDIT_NO_SKIP=1 QT_QPA_PLATFORM=xcb \
	  xvfb-run -a -s "-screen 0 1600x1000x24" $(BIN)/python -m pytest -q

# Longer fuzzing of every reader (tests/test_fuzz_readers.py): random seeds, 40x the CI example budget.
fuzz: install $(TEST_MODEL)
	FACEEDIT_FUZZ=long FACEEDIT_MODEL=$(CURDIR)/$(TEST_MODEL) FACEEDIT_NO_SKIP=1 \
	  $(BIN)/python -m pytest -q tests/test_fuzz_readers.py tests/test_corpus.py

bench: install $(TEST_MODEL)
	FACEEDIT_MODEL=$(CURDIR)/$(TEST_MODEL) $(BIN)/python benchmarks/bench_fit.py

# The wheel builds with `python -m build`, installs in a fresh venv and runs `faceedit fit` on a
# fixture outside the source tree (a few minutes: not part of `make test`).
wheel-check: $(TEST_MODEL)
	PYTHON=$(PYTHON) packaging/wheel_check.sh $(SHARED) $(CURDIR)/$(TEST_MODEL)

# A self-contained folder (PyInstaller) with the editor and the CLI, and its smoke test (slow: not in `make test`).
bundle: install $(TEST_MODEL)
	packaging/build_bundle.sh $(CURDIR)/$(BIN)/python $(SHARED) $(CURDIR)/$(TEST_MODEL)

clean:
	rm -rf build $(VENV) .pytest_cache
