# The README's two commands: `make demo` and `make test`. Each creates .venv when missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,viz,physics,link]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/midi-dancer demo

lint: $(STAMP)
	$(BIN)/ruff check .

# Two at a time (pytest-xdist, one per core), then alone the tests marked `serial` (timing to the
# millisecond, the JACK server, Link's private network: tests/conftest.py). pytest exit code 5 means
# "no tests collected": not a failure of the suite.
test: lint
	$(BIN)/python -m pytest -q -n 2 -m "not serial"; rc=$$?; [ $$rc -eq 0 ] || [ $$rc -eq 5 ]
	$(BIN)/python -m pytest -q -m serial; rc=$$?; [ $$rc -eq 0 ] || [ $$rc -eq 5 ]

bench: $(STAMP)
	$(BIN)/python bench/tracks.py
	$(BIN)/python bench/segment.py
	$(BIN)/python bench/plan.py
	$(BIN)/python bench/retarget.py
	$(BIN)/python bench/musicality.py
	$(BIN)/python bench/simbus.py

clean:
	rm -rf $(VENV) build *.egg-info
