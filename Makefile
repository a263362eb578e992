# Two commands do all set-up on a fresh machine with Python 3.11 and make:
#   make demo   -- a demo synthesis, writes demo-out/
#   make test   -- the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

demo: $(BIN)/.installed
	$(BIN)/python -m linkage_micp.demo --out demo-out

test: $(BIN)/.installed
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) demo-out .pytest_cache

# the documentation site in site/: tutorials executed, API reference from the docstrings, strict
.PHONY: docs
docs: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict
