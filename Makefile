# One command sets up and runs each job. The virtual environment lives in .venv and is
# rebuilt only when pyproject.toml changes (the stamp file records the last install); the
# system packages (libLLVM for Mitsuba, Mesa's EGL for the peer tests) come from
# scripts/setup-system.sh. The set-up ends by compiling the renderer's kernels into Numba's
# cache (.venv/.kernels records when). The benchmarks run as modules from the repository root.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
KERNELS := $(VENV)/.kernels
EXTRAS := crosscheck,test

.PHONY: setup test demo bench stress lint goldens clean

setup: $(STAMP) $(KERNELS)

$(STAMP): pyproject.toml scripts/setup-system.sh
	@bash scripts/setup-system.sh
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(BIN)/python -m pip install -qq --disable-pip-version-check -e ".[$(EXTRAS)]"
	@touch $(STAMP)

# Numba's kernel cache, filled once per install and again after a change to the renderer's
# sources, so that no later command waits for the compiler (scanline/warmup.py); and the
# packages' bytecode, which an editable install does not write and a process started with
# PYTHONDONTWRITEBYTECODE set would compile anew every time (some 75 ms of a render's start-up)
$(KERNELS): $(STAMP) $(shell find scanline -name '*.py' -not -path '*/__pycache__/*' 2>/dev/null)
	@$(BIN)/python -m compileall -q scanline crosscheck benchmarks > /dev/null
	@$(BIN)/python -m scanline.warmup
	@touch $(KERNELS)

test: setup
	@$(BIN)/python -m pytest -q

demo: setup
	@$(BIN)/python -m scanline.demo
	@$(BIN)/crosscheck report --quick -o reports/quick

bench: setup
	@$(BIN)/python -m benchmarks.run_all

stress: setup
	@STRESS_FULL=1 $(BIN)/python -m pytest -q tests/stress
	@$(BIN)/python -m benchmarks.stability

lint: setup
	@$(BIN)/ruff check scanline crosscheck tests benchmarks

goldens: setup
	@$(BIN)/python -m pytest -q tests/test_goldens.py --regenerate-goldens

clean:
	rm -rf $(VENV) out reports/quick
