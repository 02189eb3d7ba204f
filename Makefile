# The README's two commands: `make demo` (the main job) and `make test`.
# Both set everything up on first use (tools/bootstrap.py) and are fast afterwards.
# DDS confinement (loopback + per-run ROS_DOMAIN_ID) is applied by zvshape_ros/rosenv.py
# inside every entry point; `make demo ZVSHAPE_NETWORK=rig` opens it on purpose.

PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
VPY    := $(VENV)/bin/python
# A child of a bootstrapped ROS venv must not inherit its re-exec marker.
RUN    := env -u _ROS_WHEELS_BOOTSTRAP_COMPLETE -u PYTHONPATH
PYTEST_ARGS ?=

.PHONY: setup test test-fast soak soak-beside demo bench lock clean distclean colcon-check

setup:
	@$(PYTHON) tools/bootstrap.py

test: setup
	@$(RUN) $(VPY) -m pytest $(PYTEST_ARGS)

# What starts no ROS node and is not marked slow (the library, analysis, CLI, docstring
# examples): under a minute.
test-fast: setup
	@$(RUN) $(VPY) -m pytest -m "not ros and not slow" $(PYTEST_ARGS)

# The node and fuzz tests (long versions) with two busy loops on the cores.
soak: setup
	@$(RUN) $(VPY) tools/soak.py $(PYTEST_ARGS)

# The whole suite while a second `make test` runs beside it in a fresh clone (a shared CI
# machine): both must pass.
soak-beside: setup
	@$(RUN) $(VPY) tools/soak.py --beside $(PYTEST_ARGS)

demo: setup
	@$(RUN) $(VENV)/bin/zvshape demo

bench: setup
	@$(RUN) $(VPY) bench/run_all.py

# colcon build + colcon test of both packages in a scratch workspace, colcon from PyPI in a
# throwaway venv (pinned, pip's cache; minutes). test/test_colcon.py runs it (marked slow).
colcon-check:
	@$(RUN) $(PYTHON) tools/colcon_check.py

# Re-resolve the pins from requirements.txt into constraints.txt (needs the network).
lock:
	rm -rf build/lock-venv && $(PYTHON) -m venv build/lock-venv
	build/lock-venv/bin/pip install -q -r requirements.txt
	{ echo "# Exact versions for requirements.txt, resolved on CPython 3.11 / manylinux x86_64."; \
	  echo "# Regenerate with 'make lock' (then commit)."; \
	  build/lock-venv/bin/pip freeze --all | grep -v '^pip=='; } > constraints.txt

clean:
	rm -rf build *.egg-info

distclean: clean
	rm -rf $(VENV)
