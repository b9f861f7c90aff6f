# Two commands do all set-up on a fresh machine (Python >= 3.10):
#   make demo   - autonomous exploration run on the default map (report + picture in runs/demo)
#   make test   - the test suite without the long end-to-end tests (marked slow)
#   make test-slow - the long end-to-end tests (Ray, training, interrupts); CI runs both
# Both create .venv on first use. torch's CPU build is installed before the `rl` extra
# (a plain `pip install torch` pulls a multi-GB CUDA build); override with TORCH_SPEC.

PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_ARGS ?=

.PHONY: demo test test-slow lint bench docs clean-venv

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e ".[rl,real,eval,video,dev,stats,cluster]"
	touch $(STAMP)

demo: $(STAMP)
	SDL_VIDEODRIVER=$${SDL_VIDEODRIVER:-dummy} $(BIN)/python -m acslam_gym.scripts.demo --out runs/demo $(DEMO_ARGS)

test: $(STAMP)
	SDL_VIDEODRIVER=dummy MPLBACKEND=Agg $(BIN)/python -m pytest -q -n 2 -m "not slow" --durations=15

test-slow: $(STAMP)
	SDL_VIDEODRIVER=dummy MPLBACKEND=Agg $(BIN)/python -m pytest -q -n 2 -m slow --durations=15

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python -m acslam_gym.scripts.bench_env --out runs/bench

clean-venv:
	rm -rf $(VENV)
