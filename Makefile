# lerobot-daiss: `make demo` runs the main job on the embedded simulation, `make test` the suite.
# Both create .venv (Python 3.12) and install the package editable with its test extra, once.

SHELL := /bin/bash
VENV := .venv
# pyenv's python3.12 shim refuses without PYENV_VERSION; a plain python3.12 elsewhere.
PYTHON312 := $(shell (PYENV_VERSION=3.12.1 pyenv which python3.12 2>/dev/null) || \
	(python3.12 -c 'import sys' >/dev/null 2>&1 && command -v python3.12))
STAMP := $(VENV)/.installed
export HF_HUB_OFFLINE := 1
export MUJOCO_GL ?= egl
export LP_NUM_THREADS ?= 0
export PYTHONHASHSEED := 0

.PHONY: venv system-deps test test-fast demo pipeline figures table1 lint format bench clean

# LeRobot decodes dataset videos with torchcodec, which loads FFmpeg's shared libraries (4-7);
# without them it falls back to PyAV and prints a warning at every start. As root with apt,
# set-up installs Debian's ffmpeg (once); elsewhere it says what to install.
# Rerun's native viewer (daiss-viz, viz.screenshot, tests/test_nothing_leaks.py) renders on
# Vulkan; without a driver it starts, listens for a moment and dies, so its test passed or
# skipped by chance. As root with apt, set-up installs Mesa's software Vulkan (once).
system-deps:
	@if ldconfig -p 2>/dev/null | grep -q 'libavcodec\.so\.'; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "set-up: installing Debian's ffmpeg (FFmpeg libraries for torchcodec's video decoding)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
			apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null; \
	else \
		echo "set-up: no FFmpeg libraries; LeRobot will decode video with PyAV (slower) and warn" \
			"once at start. Install FFmpeg 4-7 (apt install ffmpeg, brew install ffmpeg) for torchcodec."; \
	fi
	@if ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 || ls /etc/vulkan/icd.d/*.json >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "set-up: installing Debian's mesa-vulkan-drivers (software Vulkan for Rerun's viewer)"; \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
			mesa-vulkan-drivers >/dev/null || { apt-get update -qq && \
			DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
			mesa-vulkan-drivers >/dev/null; }; \
	else \
		echo "set-up: no Vulkan driver; Rerun's native viewer and its test need one" \
			"(apt install mesa-vulkan-drivers: software Vulkan is enough)."; \
	fi

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -n "$(PYTHON312)" || { echo "Python 3.12 not found (pyenv 3.12.1 or python3.12)"; exit 1; }
	test -x $(VENV)/bin/python || $(PYTHON312) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# TEST_WORKERS=auto: one pytest worker per core, one thread each (13 min instead of 28 on
# 2 cores); a test file stays on one worker (its module fixtures are built once) and the
# files that start servers share one (tests/conftest.py). Not the default yet: a clean-clone
# run with workers still failed test_nothing_leaks' daiss-viz web test and test_cli_sim's
# replay test (both pass serially). 0 runs in this process.
TEST_WORKERS ?= 0
test: $(STAMP) system-deps
	OMP_NUM_THREADS=1 $(VENV)/bin/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --durations=25

test-fast: $(STAMP) system-deps
	$(VENV)/bin/python -m pytest -q -m 'not slow'

# The embedded simulation: the scripted clinician does the whole procedure on five seeds
# (one JSON line), then the committed PhaseACT checkpoint tries it on three held-out seeds
# through LeRobot's evaluation (daiss-eval prints its report; docs/results/phase_act_sim.md).
demo: $(STAMP) system-deps
	$(VENV)/bin/daiss-expert-eval --n-episodes 5 --start-seed 100
	$(VENV)/bin/daiss-eval --config_path=configs/eval_sim.yaml \
		--policy.path=checkpoints/phase_act_sim --eval.n_episodes=3 --output_dir=outputs/eval/demo

# record → train → evaluate at a small scale (examples/sim_pipeline.sh; about 5 min).
pipeline: $(STAMP) system-deps
	VENV_BIN=$(VENV)/bin examples/sim_pipeline.sh

# The paper's tracking figures (Figs. 6-7) from the simulated move-and-hold protocol.
figures: $(STAMP) system-deps
	$(VENV)/bin/python examples/paper_figures.py --out docs/figures

# The paper's Table I (Phase II time against the scanning weight) and Figs. 3-4, on a local
# demonstration dataset (daiss-sim-demos; docs/results.md). Resumable: run it again after a kill.
# Five trainings of TABLE1_STEPS, two at once, then 20 held-out episodes each: about 80 min on
# a 2-core CPU. With more cores raise TABLE1_JOBS.
TABLE1_ROOT ?= data/s9_demos_us
TABLE1_REPO_ID ?= daiss/s9_demos_us
TABLE1_STEPS ?= 5000
TABLE1_JOBS ?= 2
table1: $(STAMP) system-deps
	$(VENV)/bin/python examples/table1.py --dataset.repo_id=$(TABLE1_REPO_ID) \
		--dataset.root=$(TABLE1_ROOT) --steps=$(TABLE1_STEPS) --jobs=$(TABLE1_JOBS) \
		--out outputs/table1
	$(VENV)/bin/python examples/table1_figures.py --table1-out outputs/table1 --out docs/figures

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks examples
	$(VENV)/bin/ruff format --check src tests benchmarks examples

format: $(STAMP)
	$(VENV)/bin/ruff format src tests benchmarks examples
	$(VENV)/bin/ruff check --fix src tests benchmarks examples

bench: $(STAMP)
	for b in benchmarks/*.py; do $(VENV)/bin/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache
