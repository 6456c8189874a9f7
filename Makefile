# One-command entry points. Each target creates .venv if missing and installs the package.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test bench reproduce clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,ros]'
	touch $(STAMP)

demo: $(STAMP)  ## end-to-end demo on the built-in paper-like scenario (figures under out/)
	MPLBACKEND=Agg $(BIN)/offset-tracking demo --out out

TEST_WORKERS ?= 2

test: $(STAMP)  ## the whole test suite, on TEST_WORKERS processes, each test file in one of them (0: in pytest's own)
	MPLBACKEND=Agg $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile

reproduce: $(STAMP)  ## the paper's two experiments: out/reproduce/report.md (about 2 min on 2 cores)
	MPLBACKEND=Agg $(BIN)/offset-tracking reproduce --out out/reproduce

bench: $(STAMP)  ## speed benchmarks (prints tables; the NMPC's solve time per step on the study paths)
	$(BIN)/python benchmarks/bench.py
	$(BIN)/python benchmarks/nmpc_bench.py
	$(BIN)/python benchmarks/estimator_bench.py
	$(BIN)/python benchmarks/ros_bench.py

clean:
	rm -rf $(VENV) out build src/*.egg-info .pytest_cache .hypothesis
