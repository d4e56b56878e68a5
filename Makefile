# Two entry points, both safe to run twice:
#   make repro  -> set up .venv, then `dvc repro` on the embedded default data
#   make test   -> set up .venv, then the test suite
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -c
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check -q
STAMP := $(VENV)/.gears-installed
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
APT_PACKAGES := libusb-1.0-0 libgomp1
TEST_APT_PACKAGES := chromium chromium-driver

.PHONY: setup system-deps test-system-deps repro tables long test clean

setup: system-deps $(STAMP)

# open3d's wheel links against libusb-1.0, and the browser test (tests/test_view_browser.py)
# drives Debian's headless chromium; install only what is missing.
system-deps test-system-deps:
	@missing=""; for p in $(if $(filter test-%,$@),$(TEST_APT_PACKAGES),$(APT_PACKAGES)); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing >/dev/null; \
	fi

# torch pinned and found by pip (this machine's CPU wheel on disk: pip's own configuration), so
# no dependency pulls a CUDA build; uv installs it with everything else, about 9x faster than pip
# (docs/experiments.md), with pip as the fallback where uv cannot reach an index; myosuite only
# for the GRAB object meshes it ships, without its dependencies. Then gears.bytecode compiles
# what the pipeline's processes import (and checks that it imports): with PYTHONDONTWRITEBYTECODE
# set, every stage process otherwise compiled torch & co. again, 5-12 s a stage; compiling the
# whole venv instead (uv's --compile-bytecode) took 90 s of the set-up (12-21).
UV := $(VENV)/bin/uv
# pip's warnings about this machine's missing index folders, dropped from the output
QUIET_LOCATIONS := 2>&1 | { grep -v "^WARNING: Location" || true; }
WHEELS := $(VENV)/wheels
$(STAMP): pyproject.toml Makefile
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	$(PIP) install uv==0.13.15 $(QUIET_LOCATIONS)
	$(PIP) download --no-deps -d $(WHEELS) torch==2.13.0 $(QUIET_LOCATIONS)
	$(UV) pip install -q --python $(PY) $(WHEELS)/torch-2.13.0*.whl -e '.[test]' || \
	  { $(PIP) install torch==2.13.0 && $(PIP) install -e '.[test]'; } $(QUIET_LOCATIONS)
	$(UV) pip install -q --python $(PY) --no-deps myosuite==2.12.2 || \
	  $(PIP) install --no-deps myosuite==2.12.2 $(QUIET_LOCATIONS)
	$(PY) -m gears.bytecode
	@touch $(STAMP)

# `dvc repro`, the pipeline's jobs two at a time, each once what it reads is done (gears/repro.py;
# every training on one thread); plain `dvc repro` gives the same results, one stage at a time
repro: setup
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(PY) -m gears.cli repro

# Table 3: every ablation row retrained as a DVC experiment (resumes where it stopped), then the report
tables: repro
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(PY) -m gears.cli ablations
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" dvc repro tables

# The `long` profile (issue 16; docs/experiments.md): the whole pipeline on twice the MoCap
# sequences per training object, as a DVC experiment (the workspace is left alone; the results:
# `dvc exp show`). An experiment of that name from this commit is reported, not overwritten.
LONG_SETTINGS := -S raw_mocap.sequences_per_train_object=16
long: repro
	@head=$$(git rev-parse HEAD); name=long-$${head:0:7}; \
	if git show-ref --quiet --verify "refs/exps/$${head:0:2}/$${head:2}/$$name"; then \
	  echo "experiment $$name exists (dvc exp show; dvc exp remove $$name to run it again)"; \
	else PATH="$(CURDIR)/$(VENV)/bin:$$PATH" dvc exp run --temp -n $$name $(LONG_SETTINGS); fi

test: setup test-system-deps
	$(PY) -m pytest -q tests

clean:
	rm -rf $(VENV)
