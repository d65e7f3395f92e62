# graspbench: the README's commands.
VENV ?= .venv
PY := $(VENV)/bin/python
GB := $(VENV)/bin/graspbench
export MUJOCO_GL ?= egl

DEMO_SUITE ?= seed000-single
DEMO_TRIALS ?= 50
DEMO_POLICIES := --policy oracle --policy antipodal-depth --policy centroid-pca --policy random

.PHONY: setup demo test bench scenes clean

$(VENV)/.graspbench-installed: pyproject.toml policies/example_plugin/pyproject.toml scripts/setup.sh
	bash scripts/setup.sh

setup: $(VENV)/.graspbench-installed

# The main job: a head-to-head of the four baselines on identical seeded scenes.
demo: setup
	rm -rf runs/demo
	$(GB) run --suite $(DEMO_SUITE) $(DEMO_POLICIES) --trials $(DEMO_TRIALS) --seed 0 --out runs/demo
	mkdir -p results
	$(GB) table runs/demo --format md --out results/$(DEMO_SUITE).md --plot results/$(DEMO_SUITE).png \
		--calibration results/$(DEMO_SUITE)-calibration.png
	$(GB) table runs/demo --detail --format md --out results/$(DEMO_SUITE)-detail.md
	$(GB) table runs/demo --by-category --format md --out results/$(DEMO_SUITE)-categories.md
	$(GB) compare runs/demo oracle centroid-pca | tee results/$(DEMO_SUITE)-mcnemar.txt
	cp runs/demo/manifest.json results/$(DEMO_SUITE)-manifest.json

test: setup
	$(PY) -m pytest -q

bench: setup
	$(PY) -m graspbench.bench

# Render every suite's seed-0 scene to results/scenes/ (to look at).
scenes: setup
	mkdir -p results/scenes
	for s in $$($(GB) suites | awk '{print $$1}'); do $(GB) scene --suite $$s --seed 0 --out results/scenes/$$s.png; done

clean:
	rm -rf runs .pytest_cache
