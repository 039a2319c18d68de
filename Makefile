# Quick start: `make demo` then `make test`. Both create .venv and install into it if needed.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUTDIR  ?= demo-out

.PHONY: demo test test-fast lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev,plot]"
	touch $(STAMP)

demo: $(STAMP)
	@mkdir -p $(OUTDIR)
	$(BIN)/jamcli run configs/quickstart.yaml -d $(OUTDIR) --force

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check jamcli tests benchmarks

clean:
	rm -rf $(OUTDIR) .pytest_cache
