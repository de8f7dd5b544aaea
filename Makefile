# uav_isac_ros: set-up, tests, demo and benchmarks. Every target creates .venv first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv lint test demo bench reproduce plan clean

venv: $(STAMP)

$(STAMP): setup.py constraints.txt package.xml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade "pip>=24" "setuptools>=70,<80" wheel
	$(VENV)/bin/pip install --quiet -c constraints.txt -e ".[ros,test]"
	# RotorPy without its declared requirements: the parts used need only numpy and scipy (see setup.py)
	$(VENV)/bin/pip install --quiet --no-deps -c constraints.txt rotorpy==3.0.0
	touch $(STAMP)

lint: venv
	$(VENV)/bin/ruff check .

test: venv lint
	$(PY) -m pytest -q --durations=25

demo: venv
	$(PY) examples/run_demo.py

bench: venv
	$(PY) bench/bench_methods.py
	$(PY) bench/bench_scale.py --stretch
	$(PY) bench/bench_certificate.py
	$(PY) bench/bench_ros.py
	$(PY) bench/bench_startup.py
	$(PY) bench/bench_worker.py
	$(PY) bench/bench_sweep.py
	$(PY) bench/bench_soak.py
	$(PY) bench/bench_tracking.py --methods default,scp
	$(PY) bench/bench_follower.py

reproduce: venv
	$(PY) -m uav_isac_ros.reproduce --output docs

plan: venv
	$(VENV)/bin/uav-isac-plan config/paper.yaml --output plan.json --plot plan.png

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
