# Two commands on a fresh machine: `make demo` and `make test`. Each builds .venv when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench planners clean lock

# The environment is installed exactly from requirements.lock (every package pinned, with its
# hashes, for CPython 3.11 on x86_64 Linux); pyproject.toml keeps version ranges for library
# users. Elsewhere (no wheel in the lock for that platform) `make` falls back to the ranges.
# `make lock` re-resolves the lock from pyproject.toml with uv (pinned below), keeping every pin
# the lock already has that pyproject.toml still allows (uv prefers the versions in its output
# file): a new dependency does not upgrade the others. `make lock UPGRADE=--upgrade` does.
LOCK := requirements.lock
UV_VERSION := 0.13.8
LOCKED_PLATFORM := $(shell [ "$$(uname -sm)" = "Linux x86_64" ] && echo yes)

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
ifeq ($(LOCKED_PLATFORM),yes)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
else
	@echo "make: no lock for $$(uname -sm); installing from pyproject.toml's ranges" >&2
	$(BIN)/python -m pip install --quiet -e '.[dev]'
endif
	$(BIN)/python -m pip check
	touch $(STAMP)

lock:
	$(PYTHON) -m venv $(VENV)-uv
	$(VENV)-uv/bin/python -m pip install --quiet uv==$(UV_VERSION)
	cp $(LOCK) $(LOCK).new
	$(VENV)-uv/bin/uv pip compile pyproject.toml --extra dev --generate-hashes --no-header \
		--python-version 3.11 --python-platform x86_64-manylinux_2_35 $(UPGRADE) -o $(LOCK).new
	{ echo '# The exact environment of `make` and CI: `make lock` writes it from pyproject.toml.'; \
	  cat $(LOCK).new; } > $(LOCK) && rm $(LOCK).new

demo: $(STAMP)
	$(BIN)/viewgrasp run --object 003_cracker_box --pose 4 --planner fixed --verify --out runs/demo

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/latency.py

# The planner comparison of the README (73 unnamed YCB objects x 10 poses, seed 0, the arm):
# the planners' episodes, the oracle's bound, then docs/planners/. Both runs resume after a kill.
# With the default detector (DEFAULT_DETECTOR, since 2026-12-25) and the poses where a holding
# grasp exists (the search on the true mesh or antipodal2's bound; PLANNER_DETECTOR and
# PLANNER_FEASIBILITY change them; the comparison with the default of late 2026-12-24,
# antipodal2-tips6-smooth10-flatlast8-edge20-thinlast, is at commit 335dba3; with
# antipodal2-tips6-smooth10 and the referee's centres seat line, the defaults before late
# 2026-12-24, at commit b34c9a4; with antipodal2-tips6 at
# commit c6efaf0; with antipodal2 at commit baefc35; with antipodal at commit 8563070, with
# that commit's docs/detectors/feasible_ycb_other.csv).
PLANNERS ?= fixed,random,info_gain,heuristic3d,grasp_driven,pca_across,info_gain_nocost,pca_across_driven,info_gain_oa,fixed_driven,fixed_random
PLANNER_DETECTOR ?= antipodal2-tips6-smooth10-flatlast8-edge20-thinlast-patches256
PLANNER_FEASIBILITY ?= docs/detectors/feasible_ycb_other_search.csv
planners: $(STAMP)
	$(BIN)/viewgrasp benchmark --objects ycb-other --planners $(PLANNERS) --seeds 0 --verify \
		--no-plots --resume --out runs/planners_s0 --detector $(PLANNER_DETECTOR) \
		--feasibility $(PLANNER_FEASIBILITY)
	$(BIN)/python benchmarks/oracle.py --objects ycb-other --seeds 0 --witnesses runs/planners_s0 \
		--detector $(PLANNER_DETECTOR) --out runs/oracle_s0.csv
	$(BIN)/python benchmarks/planners.py --bench runs/planners_s0 --oracle runs/oracle_s0.csv \
		--out docs/planners

clean:
	rm -rf $(VENV) $(VENV)-uv runs
