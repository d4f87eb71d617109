# Two entry points do all the set-up on a fresh machine:
#   make demo   -- the main job on the bundled stereo recording: perceive, retarget, LeRobot export
#                  (installs only what it needs: the core, LeRobot's dataset writer, numba)
#   make test   -- lint, type-check, the docs site (strict), the fast suite, then the slow suite
PYTHON := $(shell scripts/find_python.sh)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEMO_STAMP := $(VENV)/.demo-installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test test-fast test-slow lint docs bench fuzz clean

# What the demo needs (the demo compiles the planner's kernels itself, beside perception).
$(DEMO_STAMP): pyproject.toml constraints.txt scripts/install_system_deps.sh
	scripts/install_system_deps.sh --demo
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -c constraints.txt -e '.[dataset,fast]'
	touch $(DEMO_STAMP)

# Everything; then numba's on-disk cache of the planner kernels, so that the first retarget
# does not compile them.
$(STAMP): $(DEMO_STAMP) scripts/hands_requirements.txt scripts/setup_hands_venv.sh
	scripts/install_system_deps.sh
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,lerobot,fast,ray,ui,docs,stereo]'
	scripts/setup_hands_venv.sh $(PYTHON)
	$(PY) -m retarget.planner.warm
	touch $(STAMP)

setup: $(STAMP)

demo: $(DEMO_STAMP)
	$(VENV)/bin/demobridge demo --out runs/demo

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2

# The slow suite on two workers; tests that share a rendered recording or a Ray cluster stay on
# one worker (their xdist_group), so they never run beside each other.
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow -n 2 --dist loadgroup

# The docs site (mkdocs.yml, docs/) into site/, in strict mode: a broken link, anchor or API
# reference fails it. Installs the docs extra into .venv when mkdocs is missing.
docs:
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	test -x $(VENV)/bin/mkdocs || $(PY) -m pip install -q -c constraints.txt -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict -d site

# Under `make -j test`, build the docs only after the set-up, never beside it.
ifneq ($(filter test,$(MAKECMDGOALS)),)
docs: | $(STAMP)
endif

test: lint docs test-fast test-slow

# A long seeded fuzz run of the scene, demo, config, camera, prompt (JSON and --prompt), image
# folder (stereo, RGB-D) and CLI readers and of the UI's HTTP routes (10,000 inputs per target).
fuzz: $(STAMP)
	DEMOBRIDGE_FUZZ_EXAMPLES=$${DEMOBRIDGE_FUZZ_EXAMPLES:-10000} DEMOBRIDGE_FUZZ_DEADLINE_S=10 \
	  $(PY) -m pytest -q -s -p no:randomly --hypothesis-show-statistics tests/fuzz

bench: $(STAMP)
	$(VENV)/bin/demobridge bench env

clean:
	rm -rf $(VENV) .venv-hands build dist *.egg-info runs site
