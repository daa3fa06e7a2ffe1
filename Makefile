# atg_maniskill: every target installs what it needs first (`make install`, fast when done).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TASK ?= button_pressing

.PHONY: install lint test test-slow bench bench-learning bench-learning-bar bench-training assets docs docs-tables lerobot-check generate clean
.SECONDARY:

install: $(STAMP)

# robomimic, for `atg export --to robomimic` and its test, without its declared dependencies: egl_probe
# (an EGL renderer probe built with cmake) and torchvision (whose wheels here need CUDA torch) are
# used by its training and rendering code, not by its dataset class, which needs only termcolor.
ROBOMIMIC := robomimic==0.3.0 termcolor

# torch first: it is the CPU build on local disk; the package's torch range then needs nothing more.
# constraints.txt pins every package to the versions the ledger's records were made with.
$(STAMP): pyproject.toml constraints.txt scripts/install/ensure_vulkan.sh scripts/install/ensure_debian_package.sh Makefile
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt torch
	$(PY) -m pip install -q -c constraints.txt -e ".[dev,cluster]"
	$(PY) -m pip install -q -c constraints.txt --no-deps $(ROBOMIMIC)
	bash scripts/install/ensure_vulkan.sh $(PY)
	bash scripts/install/ensure_debian_package.sh bubblewrap bwrap "the discriminator sandbox"
	@touch $(STAMP)

# ruff's lint and format check (settings in pyproject.toml), seconds; `make test` runs it first.
LINTED := atg_maniskill tests bench scripts
lint: install
	$(VENV)/bin/ruff check $(LINTED)
	$(VENV)/bin/ruff format --check $(LINTED)

# Two pytest workers (pytest-xdist; tests/conftest.py gives each its share of the cores and makes idle
# OpenMP threads sleep): the default suite took 451 s on a fresh clone of this 2-core machine, and
# `make test` 530 s with the install (2026-12-18). `make test-slow` runs the long checks, also on two.
TEST_WORKERS ?= 2
test: install lint
	$(PY) -m pytest -q -n $(TEST_WORKERS)

test-slow: install
	$(PY) -m pytest -q -m slow -n $(TEST_WORKERS)

bench: install
	$(PY) bench/run.py --out bench/results.json

# hours on 2 cores: generation, a training run and its evaluations per task (bench/learning.py --help)
bench-learning: install
	$(PY) bench/learning.py

# issue 30's learning bar: a cpu mouse policy from demos at a random unused generation seed, 30 episodes
# at a random unused evaluation seed, >= 80 % (about an hour on 2 cores; bench/learning_bar.py --help)
bench-learning-bar: install
	$(PY) bench/learning_bar.py

# iterations per second of the policy's training at 1 and 2 threads, and what 45 minutes afford
# (minutes on an idle machine; needs the cpu preset's datasets; bench/training_throughput.py --help)
bench-training: install
	$(PY) bench/training_throughput.py

assets: install
	$(PY) scripts/assets/build_robot.py
	$(PY) scripts/assets/build_objects.py

docs: install docs-tables
	$(PY) scripts/docs/render_docs.py

lerobot-check: install
	bash scripts/install/ensure_lerobot_venv.sh .lerobot-venv
	$(PY) scripts/lerobot/prepare_check.py runs/lerobot-check
	HF_HUB_OFFLINE=1 .lerobot-venv/bin/python scripts/lerobot/check_export.py runs/lerobot-check

docs-tables: install
	$(VENV)/bin/atg report --tables-to docs/results

# demos -> (decompose ->) generate, each only when its output is missing or older than its inputs.
runs/%/source/trajectory.h5: tasks/%.yaml $(STAMP)
	$(VENV)/bin/atg demos $* --out runs/$*/source

runs/%/skills/library.json runs/%/skills/source_demos.npz &: runs/%/source/trajectory.h5
	$(VENV)/bin/atg decompose $* --source runs/$*/source --out runs/$*/skills

NUM ?= 500
METHOD ?= autotrialgen
STRATEGY ?=
SEED ?= 0
WORKERS ?= 2

# generation resumes by itself (and does nothing when the run is complete), so it always runs.
# MimicGen's contiguous segments need the whole source demos, which libraries decomposed before
# they were kept lack: only then is such a library decomposed again.
generate: install runs/$(TASK)/skills/library.json $(if $(filter-out autotrialgen,$(METHOD)),runs/$(TASK)/skills/source_demos.npz)
	$(VENV)/bin/atg generate $(TASK) --num $(NUM) --method $(METHOD) $(if $(STRATEGY),--strategy $(STRATEGY)) \
		--seed $(SEED) --workers $(WORKERS)

clean:
	rm -rf build dist *.egg-info .pytest_cache
