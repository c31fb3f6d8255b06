# rollerctl — run `make` for this help.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= demo_out

.PHONY: help install demo test package-test lint bench urdf clean

help:  ## Show this help
	@grep -E '^[a-z]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

$(BIN)/rollerctl: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip >/dev/null
	$(BIN)/pip install -e '.[dev,bench,ros,viz]'
	@touch $@

install: $(BIN)/rollerctl  ## Create .venv and install rollerctl with the dev, bench, ros and viz extras

demo: install  ## Headless demo: sim + controller + scripted manipulation (writes demo_out/)
	$(BIN)/rollerctl demo --out $(OUT)

test: install  ## Run the test suite (unit + integration over Zenoh on loopback)
	$(BIN)/python -m pytest -q

package-test: install  ## Build the wheel, install it with deploy/install.sh into a temp prefix, run it
	$(BIN)/python -m pytest -q -m package

lint: install  ## ruff check + format check
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: install  ## Controller tick benchmark (prints p50/p99 and ratios)
	$(BIN)/rollerctl bench

urdf: install  ## Regenerate urdf/roller_grasper.urdf from rollerctl/params.py
	$(BIN)/python -m rollerctl.urdf

clean:  ## Remove the venv and outputs
	rm -rf $(VENV) $(OUT) .pytest_cache
