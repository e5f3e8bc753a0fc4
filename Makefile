# make demo : set everything up and build the fox's skeleton (outputs in out/fox)
# make test : set everything up (with the test extras) and run the test suite
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out/fox
# the development set-up includes the optional CHOLMOD solver (GPL-3, see pyproject.toml);
# `make test EXTRAS=test` leaves it out and tests the SuperLU fallback alone
EXTRAS ?= test,cholmod

.PHONY: demo test install bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# one stamp per set of inputs, so a changed pyproject.toml reinstalls
$(VENV)/.installed: pyproject.toml Makefile | $(BIN)/python
	./scripts/system-deps.sh
	$(BIN)/python -m pip install -q -e ".[$(EXTRAS)]"
	@touch $@

install: $(VENV)/.installed

demo: install
	$(BIN)/skelframe run examples/fox/fox.ply --head 148 -o $(OUT)
	@echo "outputs are in $(OUT)/ (open preview.png first)"

test: install
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python benchmarks/bench_pipeline.py

clean:
	rm -rf out build *.egg-info .pytest_cache
