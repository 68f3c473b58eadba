# The two commands a user types are `make demo` and `make test`; both create the venv when it is missing.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.drgmm-installed
# One BLAS thread for the small matrices of the core (two threads were never faster here: make bench measures it).
# The Python entry points set it themselves (drgmm_core.threads.configure_blas); these exports cover what is no
# entry point of ours (pytest, and the processes the tests start).
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
# DDS on this machine only for everything make starts (the demo, the tests, the benchmarks), where you set nothing
# (empty = unset), as drgmm_ros.env.loopback_env does: the discovery range LOCALHOST; a profile you set in either
# variable for both (Fast DDS 2 reads the first, 3 the second), else the loopback profile. The nodes of a Jazzy
# install take the user's DDS set-up as it is (ros2_ws/README.md, "The DDS environment").
DDS_PROFILE := $(or $(FASTRTPS_DEFAULT_PROFILES_FILE),$(FASTDDS_DEFAULT_PROFILES_FILE),$(CURDIR)/drgmm_ros/config/fastdds_localhost.xml)
export ROS_AUTOMATIC_DISCOVERY_RANGE := $(or $(ROS_AUTOMATIC_DISCOVERY_RANGE),LOCALHOST)
export FASTRTPS_DEFAULT_PROFILES_FILE := $(or $(FASTRTPS_DEFAULT_PROFILES_FILE),$(DDS_PROFILE))
export FASTDDS_DEFAULT_PROFILES_FILE := $(or $(FASTDDS_DEFAULT_PROFILES_FILE),$(DDS_PROFILE))

IFACE_STAMP := $(VENV)/.drgmm-interfaces-built
IFACE_DEPS  := requirements-ros-build.txt tools/build_interfaces.sh tools/cmake/venv_fixups.cmake \
               ros2_ws/src/drgmm_interfaces/package.xml ros2_ws/src/drgmm_interfaces/CMakeLists.txt \
               $(wildcard ros2_ws/src/drgmm_interfaces/msg/*.msg) \
               $(wildcard ros2_ws/src/drgmm_interfaces/srv/*.srv) \
               $(wildcard ros2_ws/src/drgmm_interfaces/action/*.action) \
               $(wildcard tools/venv_interfaces/control_msgs/*.txt tools/venv_interfaces/control_msgs/*.xml) \
               $(wildcard tools/venv_interfaces/control_msgs/msg/*.msg tools/venv_interfaces/control_msgs/action/*.action) \
               $(wildcard tools/venv_interfaces/tf2_msgs/*.txt tools/venv_interfaces/tf2_msgs/*.xml) \
               $(wildcard tools/venv_interfaces/tf2_msgs/msg/*.msg)

.PHONY: venv test test-fast demo bench models node-docs clean dds-env

venv: $(STAMP) $(IFACE_STAMP)

$(STAMP): requirements.txt requirements-test.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-test.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# drgmm_interfaces and the venv-only control_msgs and tf2_msgs (ROS 2 interfaces) built from the Jazzy wheels into
# the venv; the script is idempotent
$(IFACE_STAMP): $(STAMP) $(IFACE_DEPS)
	bash tools/build_interfaces.sh $(VENV)

# everything on TEST_WORKERS processes (pytest-xdist), each on a DDS domain of its own; a ros or install module's
# tests stay on one worker, its fixtures built once (tests/conftest.py)
TEST_WORKERS ?= 2
test: venv
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup tests

# the pure tests (no node, no DDS, no install, nothing slow: tests/conftest.py's tiers) on both cores
test-fast: venv
	$(PY) -m pytest -q -n 2 -m "not ros and not install and not slow" tests

demo: venv
	$(PY) -m drgmm_ros.cli demo --out build/demo

# the shipped models (drgmm_core/experiments/models is a symlink to models/); letters.npz needs the 2Dletters
# data (../shared/data/2Dletters or $$DRGMM_LETTERS_DIR): fails, naming the model, when one is not rebuilt
models: venv
	$(PY) -m drgmm_core.experiments.shipped --out models

# docs/nodes.md from docs/nodes.md.in and the nodes' settings tables (tests/install/test_node_docs.py checks it)
node-docs: venv
	$(PY) tools/node_docs.py

bench: venv
	$(PY) benchmarks/bench_core.py
	$(PY) benchmarks/bench_growth.py

clean:
	rm -rf build .pytest_cache

# what DDS set-up make gives the processes it starts (tests/ros/test_dds_env.py runs it)
dds-env:
	@echo ROS_AUTOMATIC_DISCOVERY_RANGE=$$ROS_AUTOMATIC_DISCOVERY_RANGE
	@echo FASTRTPS_DEFAULT_PROFILES_FILE=$$FASTRTPS_DEFAULT_PROFILES_FILE
	@echo FASTDDS_DEFAULT_PROFILES_FILE=$$FASTDDS_DEFAULT_PROFILES_FILE
