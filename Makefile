# The two commands of the README:
#   make demo   set everything up, train a Q-learner on FrozenLake and a DQN on CartPole
#   make test   set everything up, run the test suite
#   make lint   ruff (style, imports, likely bugs) and mypy (types) over the code
# Set-up makes .venv and installs torch 2.13.0 (CPU build) *before* the package, so no
# dependency ever pulls a CUDA build of torch.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
PYTEST_WORKERS ?= 2

.PHONY: setup demo test lint benchmarks clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python train.py --env sb3_cv_rl/FrozenLake-v0 --output runs
	$(BIN)/python train.py --env CartPole-v1 --output runs
	@echo "Run folders are under runs/:"
	@ls -d runs/*/*

test: $(STAMP)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

benchmarks: $(STAMP)
	$(BIN)/python benchmarks/tabular.py
	$(BIN)/python benchmarks/cartpole.py
	$(BIN)/python benchmarks/driving_speed.py

clean:
	rm -rf $(VENV) runs .pytest_cache
