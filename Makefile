# harvest-servo: the two commands a new machine needs are `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench reproduce docs clean ros-setup ros-test

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	sh scripts/ensure_gl.sh
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,ray,docs]'
	touch $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/harvest-servo simulate --world citrus --mission --fruits 6 --out out/demo

test: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check harvest_servo tests bench

# ROS 1 from Debian's packages (scripts/ensure_ros.sh: installs what is missing, makes it visible to the venv), then
# a roscore on loopback, the sim and the node: the loop closes, the halt, the latency (docs/ros.md).
ros-setup: $(STAMP)
	sh scripts/ensure_ros.sh $(VENV) --strict

ros-test: ros-setup
	MPLBACKEND=Agg $(BIN)/python -m pytest -q tests/test_node_core.py tests/test_ros_convert.py tests/test_ros_loop.py

bench: $(STAMP)
	$(BIN)/python -m bench.run --out out/bench

reproduce: $(STAMP)
	MPLBACKEND=Agg $(BIN)/harvest-servo reproduce mehta2016 --out out/mehta2016
	MPLBACKEND=Agg $(BIN)/harvest-servo reproduce wang --out out/wang

# The API reference (docs/api.md). pdoc hides the submodules of a package that defines __all__ (harvest_servo,
# config, cli, experiments.mehta2016, experiments.wang), so DOC_MODULES names those explicitly; pdoc walks the rest.
DOC_MODULES = $(BIN)/python -c "import importlib as i, pkgutil as p, harvest_servo as h; \
print(' '.join(['harvest_servo'] + [m.name for m in p.walk_packages(h.__path__, 'harvest_servo.') \
if '._' not in m.name and m.name.rpartition('.')[2] not in \
getattr(i.import_module(m.name.rpartition('.')[0]), '__all__', [m.name.rpartition('.')[2]])]))"

docs: $(STAMP)
	rm -rf out/docs
	mods=$$(MPLBACKEND=Agg $(DOC_MODULES)) && \
		MPLBACKEND=Agg $(BIN)/pdoc --docformat restructuredtext -o out/docs $$mods
	@echo "API reference: out/docs/index.html"

clean:
	rm -rf $(VENV) out .pytest_cache
