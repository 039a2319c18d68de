# Quick start: `make demo` then `make test`. Both create .venv and install into it if needed.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
DEMO_STAMP := $(VENV)/.installed-demo
OUTDIR  ?= demo-out

.PHONY: demo test test-fast lint constraints clean

# pip's own chatter (index warnings, build-backend notices) goes to a log; a failure prints it.
# The demo installs what it runs (jamcli and matplotlib); the test and lint targets add the dev
# tools on top ($(STAMP)).
$(DEMO_STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@echo "installing jamcli and its dependencies into $(VENV) (log: $(VENV)/install.log)"
	@( $(BIN)/python -m pip install -q --upgrade pip && \
	   $(BIN)/python -m pip install -q -c constraints.txt -e ".[plot]" ) >$(VENV)/install.log 2>&1 \
	  || { tail -n 30 $(VENV)/install.log; echo "install failed: see $(VENV)/install.log"; exit 1; }
	@touch $(DEMO_STAMP)

$(STAMP): $(DEMO_STAMP)
	@echo "installing the dev tools into $(VENV) (log: $(VENV)/install.log)"
	@$(BIN)/python -m pip install -q -c constraints.txt -e ".[dev,plot]" >>$(VENV)/install.log 2>&1 \
	  || { tail -n 30 $(VENV)/install.log; echo "install failed: see $(VENV)/install.log"; exit 1; }
	@touch $(STAMP)

demo: $(DEMO_STAMP)
	@mkdir -p $(OUTDIR)
	$(BIN)/jamcli run configs/quickstart.yaml -d $(OUTDIR) --force

test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=20

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

# ruff's lint rules and its formatter, then mypy on the annotated public API and stage runner
lint: $(STAMP)
	$(BIN)/ruff check jamcli tests benchmarks examples docs tools
	$(BIN)/ruff format --check jamcli tests benchmarks examples docs tools
	$(BIN)/mypy

# pin what is installed now (after a deliberate upgrade; say so in CHANGELOG.md)
constraints: $(STAMP)
	@{ sed -n 1,2p constraints.txt; $(BIN)/python -m pip freeze --exclude-editable | grep -v '^jamcli'; } > constraints.new && mv constraints.new constraints.txt

clean:
	rm -rf $(OUTDIR) .pytest_cache

# The docs site (mkdocs.yml): the docs extra in the same .venv; the build executes the tutorials
DOCS_STAMP := $(VENV)/.docs-installed
.PHONY: docs docs-serve docs-test docs-figures
# (MkDocs' own banner about its 2.0 says nothing about this site)
docs docs-serve docs-test: export NO_MKDOCS_2_WARNING = 1

$(DOCS_STAMP): pyproject.toml $(STAMP)
	@echo "installing the docs extra into $(VENV) (log: $(VENV)/install.log)"
	@$(BIN)/python -m pip install -q -c constraints.txt -e ".[docs]" >>$(VENV)/install.log 2>&1 \
	  || { tail -n 30 $(VENV)/install.log; echo "install failed: see $(VENV)/install.log"; exit 1; }
	@touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(BIN)/mkdocs build --strict

docs-serve: $(DOCS_STAMP)
	$(BIN)/mkdocs serve

# the generated reference's coverage and a strict build (which runs every tutorial)
docs-test: $(DOCS_STAMP)
	$(BIN)/python -m pytest -q tests/system/test_docs.py

# the concept pages' own figures (docs/figures/concept-*.png; the others come from examples/)
docs-figures: $(STAMP)
	$(BIN)/python tools/concept_figures.py
