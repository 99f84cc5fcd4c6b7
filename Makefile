# fmurig: the two set-up commands are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv build demo test clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet -e ".[all,test]"
	touch $(STAMP)

# byte code for the editable install, as a wheel's install writes it (a run starts faster)
build: $(STAMP)
	$(BIN)/python -m compileall -q fmurig
	$(BIN)/fmurig build

demo: build
	$(BIN)/fmurig demo

# four processes for most tests (many wait on child FMU hosts and validate runs: four keep two cores busy), then
# the timing-sensitive ones (marked serial) alone; the
# slowest are listed at the end (those over ~20 s are marked slow)
test: build
	$(BIN)/python -m pytest -q -n 4 --dist loadgroup -m "not serial" --durations=15
	$(BIN)/python -m pytest -q -m serial --durations=5

clean:
	rm -rf fmus results
