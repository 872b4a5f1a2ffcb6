# Every target bootstraps .venv itself, so each works as the first command on a fresh clone.
# The environment is locked: requirements.lock pins every package (make lock regenerates it).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.hexfem-installed
SCENE  ?= pipeline/scenes/pavilion.toml
LOCK   := requirements.lock

.PHONY: setup test report bench lock clean

$(STAMP): pyproject.toml $(LOCK)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c $(LOCK) pip
	$(PY) -m pip install --quiet --disable-pip-version-check -c $(LOCK) -e '.[test,sweep]'
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

report: $(STAMP)
	$(VENV)/bin/hexfem run $(SCENE)

bench: $(STAMP)
	@mkdir -p bench/results
	@for script in bench/bench_*.py; do echo "== $$script"; $(PY) $$script || exit 1; done

# A new lock: the newest versions pyproject.toml allows, installed into a scratch venv.
lock:
	rm -rf .lock-venv
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip
	.lock-venv/bin/python -m pip install --quiet '.[test,sweep]'
	{ sed -n '/^#/p' $(LOCK); \
	  echo "pip==$$(.lock-venv/bin/python -m pip --version | cut -d' ' -f2)"; \
	  .lock-venv/bin/python -m pip freeze --exclude hexfem; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)
	rm -rf .lock-venv

clean:
	rm -rf $(VENV) reports/*/ .pytest_cache bench/results
