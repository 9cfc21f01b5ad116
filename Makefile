# bimanual -- developer entry points.
#
#   make            same as `make test`
#   make .venv      create/refresh the virtualenv (also: make venv); installs the lock's
#                   pins with uv (about 10x faster than pip here), or with pip without uv;
#                   uv hard-links the files from its cache (a copy where the cache is on
#                   another file system)
#   make test       unit tests + every notebook under notebooks/ (nbmake)
#   make demo       a first run that fits a coffee break (about 3 minutes here): one short
#                   trial of each design on its own task, three at once, with a progress
#                   bar; writes out/demo/report.html and a Meshcat replay per design and
#                   prints where they are (python -m bimanual.course.first_run; ARGS='...').
#   make compare    the full comparison: every design on every task it can attempt,
#                   COMPARE_TRIALS (3) seeds per cell, each task's own time limit, two
#                   workers, into out/compare (resumable; about 30 minutes here).
#                   (The hand-over station alone: python -m bimanual.course.demo.)
#   make lab        JupyterLab on notebooks/
#   make bench      run each benchmarks/*.py (each prints JSON)
#   make lock       re-freeze requirements-lock.txt from .venv
#   make lock-upgrade  resolve the newest allowed versions afresh, then freeze
#   make clean      remove .venv and out/
#
# Python: tools/find_python.sh picks a Python >= 3.12 (Drake 1.58 needs it);
# override with `make PYTHON=/path/to/python3.12`. To switch interpreters for
# an existing venv, run `make clean` first.
# Extra pytest arguments: make test PYTEST_ARGS='-k meshcat -x' (default: quiet, the 25 slowest listed)
# Test processes: make test TEST_WORKERS=1 (default: one per core, pytest-xdist)

SHELL := /bin/bash
.DEFAULT_GOAL := test

VENV := .venv
PY := $(VENV)/bin/python
LOCK := requirements-lock.txt
# The stamp is newer than pyproject.toml and the lock once they are installed,
# so re-runs skip pip entirely.
STAMP := $(VENV)/.installed
LOCK_ARGS := $(if $(wildcard $(LOCK)),-c $(LOCK))
PYTEST_ARGS ?= -q --durations=25
TEST_WORKERS ?= auto
COMPARE_TRIALS ?= 3

.PHONY: test demo compare lab bench lock lock-upgrade clean venv .venv

venv .venv: $(STAMP)
	@:

$(STAMP): pyproject.toml $(wildcard $(LOCK)) tools/find_python.sh
	@set -e; \
	if ! $(PY) -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then \
	  base=$$(PYTHON='$(PYTHON)' tools/find_python.sh) || exit 1; \
	  echo "bimanual: creating $(VENV) with $$base ($$($$base -V 2>&1))"; \
	  rm -rf $(VENV); \
	  "$$base" -m venv $(VENV); \
	fi; \
	echo "bimanual: venv python is $$($(PY) -c 'import sys; print(sys.executable, sys.version.split()[0])')"; \
	if $(PY) -m pip install -q uv && \
	   UV_LINK_MODE=hardlink $(PY) -m uv pip install -q --python $(PY) $(LOCK_ARGS) -e '.[dev]'; then :; \
	else \
	  echo "bimanual: uv unavailable; installing with pip"; \
	  $(PY) -m pip install -q --upgrade pip; \
	  $(PY) -m pip install -q $(LOCK_ARGS) -e '.[dev]'; \
	fi; \
	touch $@

# Runs tests/ and, when there are any, the notebooks. pytest's exit code 5
# ("no tests collected") is not a failure here; every other failure propagates.
test: $(STAMP)
	@args="tests"; \
	if [ -n "$$(find notebooks -name '*.ipynb' -not -path '*/.ipynb_checkpoints/*' 2>/dev/null | head -n 1)" ]; then \
	  args="tests notebooks"; \
	else \
	  echo "make test: no notebooks under notebooks/ yet; running tests/ only"; \
	fi; \
	rc=0; $(PY) -m pytest $$args --nbmake -n $(TEST_WORKERS) --dist loadgroup $(PYTEST_ARGS) || rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: no tests collected"; rc=0; fi; \
	exit $$rc

# Extra arguments: make demo ARGS='--seed 5', make compare ARGS='--designs signaling'
demo: $(STAMP)
	$(PY) -m bimanual.course.first_run --out out/demo $(ARGS)

compare: $(STAMP)
	$(PY) -m bimanual compare --trials $(COMPARE_TRIALS) --workers 2 --out out/compare $(ARGS)

lab: $(STAMP)
	@mkdir -p notebooks
	$(VENV)/bin/jupyter lab --notebook-dir=notebooks

# Each benchmark prints its own JSON to stdout; a failing one fails the target.
bench: $(STAMP)
	@set -e; shopt -s nullglob; files=(benchmarks/*.py); \
	if [ $${#files[@]} -eq 0 ]; then echo "make bench: no benchmarks/*.py yet"; fi; \
	for f in "$${files[@]}"; do echo "# $$f" >&2; $(PY) "$$f"; done

# Writes $(LOCK) from the venv whose python is $(1).
define freeze
	@{ \
	  echo "# Exact versions tested for bimanual (a pip constraints file)."; \
	  echo "# Produced by \`make lock\`: \`pip freeze --exclude-editable\` of the project venv"; \
	  echo "# (.venv, made by \`make .venv\` = pip install -c $(LOCK) -e '.[dev]'), with"; \
	  echo "# $$($(1) -c 'import sys, platform; print("Python", sys.version.split()[0], "on", platform.system(), platform.machine())')."; \
	  echo "# Refresh: \`make lock\` freezes .venv as it is; \`make lock-upgrade\` resolves the"; \
	  echo "# newest versions pyproject.toml allows in a scratch venv and freezes those."; \
	  echo "# Install with: pip install -c $(LOCK) -e '.[dev]'. As constraints (-c), pins of"; \
	  echo "# packages a platform does not need (e.g. Mosek off x86_64) are harmless."; \
	  $(1) -m pip freeze --exclude-editable | grep -viE '^(bimanual|pip|wheel)[= @]'; \
	} > $(LOCK).tmp
	@mv $(LOCK).tmp $(LOCK)
	@echo "make lock: wrote $(LOCK) ($$(grep -c '==' $(LOCK)) pins)"
endef

# Freeze exactly what .venv has (after `make` installed a new dependency from
# pyproject.toml, or after a deliberate `.venv/bin/pip install -U x`).
lock: $(STAMP)
	$(call freeze,$(PY))
	@touch $(STAMP)

# Newest versions that pyproject.toml allows, resolved without the old lock.
lock-upgrade:
	@set -e; base=$$(PYTHON='$(PYTHON)' tools/find_python.sh); \
	rm -rf $(VENV)-lock; "$$base" -m venv $(VENV)-lock; \
	$(VENV)-lock/bin/python -m pip install -q --upgrade pip; \
	$(VENV)-lock/bin/python -m pip install -q -e '.[dev]'
	$(call freeze,$(VENV)-lock/bin/python)
	rm -rf $(VENV)-lock
	@echo "make lock-upgrade: now run \`make test\` (it reinstalls .venv from the new lock)"

clean:
	rm -rf $(VENV) $(VENV)-lock out/
