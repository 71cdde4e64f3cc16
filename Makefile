# gridnav: the two commands of the README, plus benchmarks.
#   make run    set up .venv if needed, then run the main job
#   make test   set up .venv if needed, then run the whole test suite
#   make test-long  the long end-to-end checks (test_long/: a fleet measurement, a transfer run,
#               a recorded session replayed, Ctrl-C of the experiment commands)
#   make test-ray  also install Ray (requirements-ray.txt), then run the Ray test (test_ray/)
#   make test-console  also install Chromium (apt) and Selenium (requirements-console.txt), then
#                  run the lab console's browser test (test_console/)
#   make bench  set up .venv if needed, then run the benchmarks (writes docs/benchmarks.md and
#               docs/results/perception.md)

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
# The ground first, the roof last: gridnav_bringup's `bringup` wrapper in .venv/bin must be the
# one pip writes last (gridnav_sim keeps an old `bringup` that says where it went).
PKGS   := gridnav_core gridnav_firebird gridnav_sim gridnav_perception gridnav_agent gridnav_viz
ROOF   := gridnav_bringup
SETUPS := $(foreach p,$(PKGS) $(ROOF),src/$(p)/setup.py src/$(p)/package.xml)
STAMP  := $(VENV)/.gridnav-installed

.PHONY: run test test-long test-ray test-console bench setup clean

setup: $(STAMP)

$(STAMP): requirements.txt $(SETUPS) tools/ros2_lite/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps $(foreach p,$(PKGS),-e src/$(p))
	$(PY) -m pip install --quiet --no-deps --force-reinstall -e src/$(ROOF)
	# A small `ros2` (run, topic list/echo/hz, node list) only where no real
	# ros2cli is importable; it defers to a real one at run time (docs/ros2_cli.md).
	$(PY) -c "import ros2cli" 2>/dev/null || $(PY) -m pip install --quiet --no-deps -e tools/ros2_lite
	touch $@

run: $(STAMP)
	$(PY) -m gridnav_bringup.quickstart

# Two workers, a test file each at a time: the suite mostly waits on processes and DDS, so two
# files side by side fit 2 cores (every test claims its own ROS domain, namespaces and ports).
test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadfile

# The long end-to-end checks: outside pytest.ini's testpaths, so `make test` keeps within its
# 15 minutes; .ci/run calls this target too.
test-long: $(STAMP)
	$(PY) -m pytest test_long

# Ray is optional (reproduce --backend ray): its test is outside pytest.ini's testpaths.
test-ray: $(STAMP)
	$(PY) -m pip install --quiet -r requirements-ray.txt
	$(PY) -m pytest test_ray

# The lab console in a real browser: the distribution's Chromium and its driver (no downloaded
# browser), Selenium from PyPI; outside pytest.ini's testpaths, as the Ray test is.
test-console: $(STAMP)
	command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
		{ apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium chromium-driver; }
	$(PY) -m pip install --quiet -r requirements-console.txt
	GRIDNAV_BROWSER_REQUIRED=1 $(PY) -m pytest test_console

bench: $(STAMP)
	$(PY) -m pip install --quiet -r requirements-bench.txt
	$(PY) bench/sim_throughput.py
	$(PY) bench/perception_fps.py
	$(PY) bench/perception_robustness.py
	$(PY) bench/loop_latency.py
	$(PY) bench/loop_latency.py --modes separate --fastdds-profile config/fastdds.xml
	$(PY) bench/transport_profiles.py
	$(PY) bench/learning.py
	$(PY) bench/paper_preset_time.py
	# The lab console's figures need the browser of `make test-console`; without it they are left out.
	if command -v chromium >/dev/null && command -v chromedriver >/dev/null; then \
		$(PY) -m pip install --quiet -r requirements-console.txt && \
		$(PY) bench/console.py && \
		$(PY) bench/loop_latency.py --console --sizes 640x512 --modes separate; \
	fi
	$(PY) bench/collect.py

clean:
	rm -rf $(VENV) build .pytest_cache
