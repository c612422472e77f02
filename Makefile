# Two commands on a fresh machine: `make run` and `make test` (each sets up .venv if needed).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv fmu run test lint explore paper interop bench clean mutate

# setuptools prints "Editable installation. Please be careful with folders in your working directory ..."
# on every editable install whatever the project (an information note, setuptools/command/editable_wheel.py):
# filtered by its text, every other warning of the build still shows (tests/test_architecture.py keeps the
# package list complete, the cause of the "Package would be ignored" warnings).
PIP_INSTALL := PYTHONWARNINGS="ignore:Editable installation" $(BIN)/python -m pip install -q

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(PIP_INSTALL) -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# dist/BallScrewPlant.fmu, dist/BallScrewController.fmu and dist/BallScrewSystem.ssp
fmu: $(STAMP)
	$(BIN)/python -m ballscrew_cosim.fmu_build --out dist

# The default scenario: PI+AFF tracking 400 nm, dual-mode preset, accuracy-controlled (RMS deviation of
# the nut position about 1e-3 of the amplitude), each metric with its estimated numerical error and its
# change at a tenth of the tolerance.
run: fmu
	$(BIN)/ballscrew run --preset dual-mode --controller aff --amplitude-nm 400 --tolerance 1e-3 \
		--check-convergence --summary results/aff_400nm_dual-mode.json \
		--out results/aff_400nm_dual-mode.csv --plot results/aff_400nm_dual-mode.png

# Two test processes (pytest-xdist), the tests handed out as the processes free up (worksteal): the
# suite waits on child processes and timeouts more than it computes.
test: lint
	$(BIN)/python -m pytest -q -n 2 --dist worksteal

# ruff over the tree; mypy over a link tree of the ballscrew_cosim namespace (mypy cannot follow the
# editable install's import hook, and the package's folders are not named as its modules).
TYPECHECK := build/typecheck
lint: $(STAMP)
	$(BIN)/ruff check .
	mkdir -p $(TYPECHECK)/ballscrew_cosim
	for d in model cosim fmu_build; do ln -sfn ../../../$$d $(TYPECHECK)/ballscrew_cosim/$$d; done
	cd $(TYPECHECK) && ../../$(BIN)/mypy --config-file ../../pyproject.toml --cache-dir ../mypy_cache -p ballscrew_cosim

paper: fmu
	$(BIN)/ballscrew paper --out results/paper

interop: fmu
	$(BIN)/ballscrew interop --dist dist

bench: fmu
	$(BIN)/ballscrew bench --out results

clean:
	rm -rf dist build results

# Property tests with random draws and 50x the examples (not in CI): prints any new counterexample,
# to be pinned as an @example. See tests/properties.py.
explore: $(STAMP)
	HYPOTHESIS_PROFILE=explore $(BIN)/python -m pytest -q tests/test_stepper_invariants.py tests/test_controller_properties.py

# Mutation testing with cosmic-ray (not in CI): model/ and the FMI master, each module against the test
# files that cover it (pyproject.toml, [tool.ballscrew-mutate]); the report with every survivor (file and
# line) in build/mutation/report.md. The mutants are applied in place and undone: commit first. Sessions
# resume where they stopped; MODULES="model/plant.py ..." runs some, MUTATE_OPTIONS=--fresh starts over.
MUTATE_STAMP := $(VENV)/.installed-mutate
$(MUTATE_STAMP): $(STAMP)
	$(PIP_INSTALL) -e '.[test,mutate]'
	touch $(MUTATE_STAMP)

mutate: $(MUTATE_STAMP)
	$(BIN)/python -m tests.mutate $(MUTATE_OPTIONS) $(MODULES)
