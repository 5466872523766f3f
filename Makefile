# Two commands on a fresh machine: `make demo` and `make test`. Each creates .venv when it is missing.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TORCH := torch==2.13.0

.PHONY: demo test test-slow lint format bench gallery notebooks table1 venv system-deps clean

venv: $(STAMP)

# open3d needs libusb-1.0 from Debian. Install it when we can (root + apt-get), otherwise say which package is missing.
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = "0" ]; then \
	    echo "installing the Debian package libusb-1.0-0 (needed by open3d)"; \
	    (apt-get install -y -qq libusb-1.0-0 >/dev/null 2>&1 || (apt-get update -qq >/dev/null && apt-get install -y -qq libusb-1.0-0 >/dev/null)) \
	      || { echo "error: could not install libusb-1.0-0; install it with: apt-get install libusb-1.0-0"; exit 1; }; \
	  else \
	    echo "error: libusb-1.0.so.0 is missing (open3d needs it); install the Debian package libusb-1.0-0, e.g. sudo apt-get install libusb-1.0-0"; exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml | system-deps
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (crossgrasp needs Python 3.11)"; exit 1; }
	@[ -x $(BIN)/python ] || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -qq --upgrade pip
	@# torch first, pinned: an unpinned resolve pulls a multi-GB CUDA build (docs/STACK.md). -qq: errors only (the
	@# machines' pip configuration names package folders that may not exist, one warning each).
	$(BIN)/python -m pip install -qq $(TORCH)
	$(BIN)/python -m pip install -qq -e ".[test,notebook,ray]" $(TORCH)
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/crossgrasp demo

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q -n 2 -m "not slow and not gpu"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m "slow and not gpu"

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_hands.py

gallery: $(STAMP)
	$(BIN)/crossgrasp hands gallery --out docs/img/hand_gallery.png

# Run the notebooks in fresh kernels from an empty folder and store their outputs and figures (tools/run_notebooks.py).
notebooks: $(STAMP)
	$(BIN)/python tools/run_notebooks.py

# Table 1 of the shipped student on the whole YCB test split (recipes/eval/table1_student.yaml: 73 objects x 24 poses
# x 5 hands, ~6 h of 2 cores), in chunks of 4 objects written as they finish: stop it at any time and run it again to
# go on. Then the table and the per-object heat map. The old clone's: make table1 TABLE1=eval/table1 PLOT=table1_full
TABLE1 := eval/table1_student
PLOT := table1_student
# ATEN_CPU_CAPABILITY=avx2: the committed records ran torch's AVX2 kernels (an AVX-512 machine rounds differently).
table1: $(STAMP)
	ATEN_CPU_CAPABILITY=avx2 $(BIN)/crossgrasp table1 $(TABLE1) --resume
	$(BIN)/crossgrasp table1 $(TABLE1) --report --plot docs/img/$(PLOT).png

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
