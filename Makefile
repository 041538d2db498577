# A newcomer needs two commands: `make demo` and `make test`; each installs what it needs first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.dexvil-installed

# In dexvil's own workspace the expert files sit in ../shared/experts (no network needed);
# elsewhere they are fetched from their public URLs and verified.
SHARED_EXPERTS := $(abspath ../shared/experts)
ifneq ($(wildcard $(SHARED_EXPERTS)/hand_dapg),)
export DEXVIL_EXPERTS_URL ?= $(SHARED_EXPERTS)
endif

.PHONY: install demo test test-all docs bench

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,docs,rl,ray,lerobot,tensorboard]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/dexvil demo

test: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q --durations=15  # the slowest tests, to keep the suite near 10 min

test-all: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q -m ''

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_env.py
