# Two entry points, each making its own virtual environment (.venv) on first use:
# `make demo` installs mavtrack and what it runs on (numpy, scipy, pydantic, pymavlink) only;
# `make test` adds the test tools and the optional extras to the same .venv.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: demo scenario test lint venv test-venv clean

$(BIN)/activate: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	$(BIN)/python -m mavtrack.mavlink.install_dialect  # so mavlogdump.py --dialect mavtrack works
	touch $(BIN)/activate

# the figures (matplotlib): without them --plots says so and the command does the rest
$(VENV)/.plots-installed: $(BIN)/activate
	$(BIN)/python -m pip install --quiet -e '.[plots]'
	touch $@

# pytest, ruff, mypy, MAVProxy, FilterPy, matplotlib, and the pymavlink that generated
# mavtrack/mavlink/generated/ (the test extra pins it)
$(VENV)/.test-installed: $(BIN)/activate
	$(BIN)/python -m pip install --quiet -e '.[test,plots]'
	$(BIN)/python -m mavtrack.mavlink.install_dialect  # again: the pin may change pymavlink
	touch $@ $(VENV)/.plots-installed

venv: $(BIN)/activate

test-venv: $(VENV)/.test-installed

demo: venv
	$(BIN)/mavtrack demo --speed 50 --outdir $(OUT)/demo

scenario: venv $(VENV)/.plots-installed
	$(BIN)/mavtrack scenario scenario2 --runs 100 --seed 1 --json $(OUT)/scenario2.json --plots $(OUT)/scenario2

lint: test-venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache .hypothesis

# Regenerate mavtrack/mavlink/generated/ from mavtrack/mavlink/mavtrack.xml (pymavlink's mavgen).
.PHONY: generate
generate: test-venv
	$(BIN)/python -m mavtrack.mavlink.generate
