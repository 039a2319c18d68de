# Quick start: `make demo` then `make test`. Both create .venv and install into it if needed.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUTDIR  ?= demo-out

.PHONY: demo test test-fast lint clean

# pip's own chatter (index warnings, build-backend notices) goes to a log; a failure prints it
$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@echo "installing jamcli and its dependencies into $(VENV) (log: $(VENV)/install.log)"
	@( $(BIN)/python -m pip install -q --upgrade pip && \
	   $(BIN)/python -m pip install -q -e ".[dev,plot]" ) >$(VENV)/install.log 2>&1 \
	  || { tail -n 30 $(VENV)/install.log; echo "install failed: see $(VENV)/install.log"; exit 1; }
	@touch $(STAMP)

demo: $(STAMP)
	@mkdir -p $(OUTDIR)
	$(BIN)/jamcli run configs/quickstart.yaml -d $(OUTDIR) --force

test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=20

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check jamcli tests benchmarks

clean:
	rm -rf $(OUTDIR) .pytest_cache
