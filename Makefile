# The README's two commands. Each creates .venv when missing and installs the package into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test fuzz bench clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[dev,gym,export,gltf]"
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/neuroanimator demo --out out/demo --overwrite

test: $(STAMP)
	$(BIN)/ruff check neuroanimator tests benchmarks
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

# The command-line fuzz harness on a longer budget than `make test` gives it.
fuzz: $(STAMP)
	NEUROANIMATOR_FUZZ_EXAMPLES=200 $(BIN)/python -m pytest -q tests/test_fuzz_cli.py -s

bench: $(STAMP)
	$(BIN)/neuroanimator bench table2
	$(BIN)/neuroanimator bench fig12

clean:
	rm -rf out .pytest_cache
