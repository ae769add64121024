# Two commands on a fresh machine: `make demo` and `make test`. Each builds .venv when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench planners clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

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
PLANNERS ?= fixed,random,info_gain,heuristic3d,grasp_driven,pca_across,info_gain_nocost
planners: $(STAMP)
	$(BIN)/viewgrasp benchmark --objects ycb-other --planners $(PLANNERS) --seeds 0 --verify \
		--no-plots --resume --out runs/planners_s0 \
		--feasibility docs/detectors/feasible_ycb_other.csv
	$(BIN)/python benchmarks/oracle.py --objects ycb-other --seeds 0 --out runs/oracle_s0.csv
	$(BIN)/python benchmarks/planners.py --bench runs/planners_s0 --oracle runs/oracle_s0.csv \
		--out docs/planners

clean:
	rm -rf $(VENV) runs
