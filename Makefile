# bgc -- the two commands a new user needs are `make demo` and `make test`.
# Both create the virtual environment .venv on first use (only Python 3.11 is required).

PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.bgc-installed

.PHONY: demo test fuzz generate figures chapter bench lint clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m tools.demo

test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto

# A fuzzing campaign: the properties of tests/test_fuzz.py (front end) and tests/test_fuzz_backends.py
# (check, compile, build, import, FMU) on FUZZ_EXAMPLES new random examples each (make test runs a
# few, always the same); failing examples are kept in build/hypothesis and tried first next time.
# About a second per back-end example.
FUZZ_EXAMPLES ?= 1000

fuzz: $(STAMP)
	BGC_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python -m pytest -q -n auto --hypothesis-show-statistics \
		tests/test_fuzz.py tests/test_fuzz_backends.py

generate: $(STAMP)
	$(BIN)/python -m tools.regen

figures: $(STAMP)
	$(BIN)/python -m tools.figures --out docs/figures

chapter: $(STAMP)
	$(BIN)/python -m tools.chapter --out docs/chapter-results.md --readme README.md

# benchmarks/results.md and results.json (about 15 minutes; installs the BondGraphTools peer
# into build/peer-venv on first use).
bench: $(STAMP)
	$(BIN)/python -m benchmarks.run

lint: $(STAMP)
	$(BIN)/ruff check bgc tests tools benchmarks examples

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
