# uam_torchrl — the two commands a newcomer needs: `make run` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
TORCH_VERSION ?= 2.13.0
STAMP := $(VENV)/.installed

.PHONY: install install-browser run test test-quick lint bench paper soak clean gpu-wheels

install: $(STAMP)

# torch first and pinned, from whatever index pip is configured with: on Linux PyPI serves a
# multi-GB CUDA build. TORCH_INDEX_URL (empty: pip's own index) is passed as --index-url to the
# torch install alone; `make install TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu` takes
# the CPU build.
TORCH_INDEX_URL ?=
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(if $(TORCH_INDEX_URL),--index-url $(TORCH_INDEX_URL) )torch==$(TORCH_VERSION)
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

# The paper's proposed setting: CommNet + centralized critic, POMDP, 5 500 training episodes.
run: $(STAMP)
	$(BIN)/python run.py algo=commnet_ctde obs=pomdp

# One pytest worker per core, a whole file to each (its module fixtures are built once).
TEST_WORKERS ?= 2
test: lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

# The inner loop, in under 2 minutes: the suite without its `slow` tests (whole runs, sweeps, benches).
test-quick: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not slow"

# Style is checked, not argued: `ruff check --fix . && ruff format .` repairs what this finds.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Debian's Chromium, for the dashboard's headless-browser tests (they skip, saying why, without it).
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
install-browser:
	@command -v chromium >/dev/null || { $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium >/dev/null; }
	@chromium --version

bench: $(STAMP)
	$(BIN)/python bench/env_throughput.py
	$(BIN)/python bench/profile_env.py
	$(BIN)/python bench/profile_env.py --compile
	$(BIN)/python bench/scale.py
	$(BIN)/python bench/rollout_memory.py

# What bench/gpu_check.sh needs on a GPU machine that its image lacks (it has a CUDA torch and
# Python 3.12, and no registry): these wheels, pinned to the versions make install takes, into .whl/.
# antlr4-python3-runtime (omegaconf's parser) is published as a source archive only: built here.
GPU_WHEELS := torchrl==0.15.0 tensordict==0.15.7 pyvers==0.2.3 hoptorch==0.1.4 hydra-core==1.3.8 \
	omegaconf==2.3.1 gymnasium==1.4.0 farama-notifications==0.0.6 pettingzoo==1.28.0
gpu-wheels: $(STAMP)
	mkdir -p .whl
	$(BIN)/python -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.12 \
	  --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
	  --platform any -d .whl $(GPU_WHEELS)
	$(BIN)/python -m pip wheel --quiet --no-deps -w .whl antlr4-python3-runtime==4.9.3
	@ls .whl

# 10^7 fuzzed agent-steps, every invariant of docs/environment.md (Section 14) after every step.
soak: $(STAMP)
	$(BIN)/python bench/soak.py

# The paper's evaluation end to end (docs/results.md), two jobs at a time, then the report:
#   paper          POMDP, 10 seeds (two jobs of 5 trained together): every algorithm of the paper, the
#                  greedy dispatcher and PPO's CommNet
#   paper_fomdp    FOMDP, 3 seeds (trained together): every learner of the paper and PPO's CommNet
#   paper_learners POMDP, 5 seeds (trained together): the architectural claims under PPO
# (each sweep's algorithms are listed once, in conf/experiment/<sweep>.yaml)
# A stopped `make paper` continues with PAPER_DIR=multirun/paper-<its date> make paper: finished jobs
# are skipped and cut ones resumed. Each sweep's wall time goes to $(PAPER_DIR)/wall_time.txt. A failed job does not stop the others; the
# report names it and make still exits non-zero. One sweep alone: PAPER_SWEEPS=paper_fomdp make paper.
PAPER_STAMP := $(shell date +%Y%m%d-%H%M%S)
PAPER_DIR ?= multirun/paper-$(PAPER_STAMP)
PAPER_JOBS ?= 2
PAPER_SWEEPS ?= paper paper_fomdp paper_learners
PAPER_SWEEP = hydra/launcher=joblib hydra.launcher.n_jobs=$(PAPER_JOBS) threads=1 logger.tensorboard=true
paper: $(STAMP)
	@status=0; \
	mkdir -p $(PAPER_DIR); \
	for sweep in $(PAPER_SWEEPS); do \
	  start=$$(date +%s); \
	  $(BIN)/python run.py -m +experiment=$$sweep $(PAPER_SWEEP) hydra.sweep.dir=$(PAPER_DIR)/$$sweep || status=1; \
	  echo "$$sweep: $$(( $$(date +%s) - start )) s" >> $(PAPER_DIR)/wall_time.txt; \
	done; \
	$(BIN)/python -m uam_torchrl.report $(PAPER_DIR) --out docs/paper --compact || status=1; \
	exit $$status

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
