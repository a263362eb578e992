# Two commands do all set-up on a fresh machine with Python 3.11 and make:
#   make demo   -- a demo synthesis, writes demo-out/
#   make test   -- the test suite
# Both install the locked versions of constraints.txt (the versions the suite was last run
# with). `make test-latest` runs the suite against the newest releases instead, in .venv-latest;
# `make lock` rewrites constraints.txt from a fresh resolution.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
LOCK := constraints.txt
EXTRAS := dev
LOCK_EXTRAS := dev,docs,cad,dask

.PHONY: demo test test-latest lock clean browser

$(BIN)/.installed: pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e '.[$(EXTRAS)]'
	touch $@

demo: $(BIN)/.installed
	$(BIN)/python -m linkage_micp.demo --out demo-out

test: $(BIN)/.installed browser
	$(BIN)/python -m pytest -q -n 2

# The viewer's browser test drives Debian's Chromium (tests/test_viewer.py); installed here when
# missing and this is root on a Debian machine, else that one test is skipped (outside CI).
browser:
	@if [ ! -x /usr/bin/chromium ]; then \
	    if [ "$$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then \
	        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	    else echo "note: no /usr/bin/chromium (apt-get install chromium): the viewer's browser test will be skipped"; fi; \
	fi

test-latest: browser
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[$(EXTRAS)]'
	.venv-latest/bin/python -m pip freeze --exclude-editable > .venv-latest/versions.txt
	.venv-latest/bin/python -m pytest -q -n 2

lock:
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install --quiet -e '.[$(LOCK_EXTRAS)]'
	.venv-lock/bin/python -m pip freeze --exclude-editable > $(LOCK)
	rm -rf .venv-lock

clean:
	rm -rf $(VENV) .venv-latest .venv-lock demo-out .pytest_cache site

# the documentation site in site/: tutorials executed, API reference from the docstrings, strict
.PHONY: docs
docs: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict
