# gyrocal: the lab runs and the developer chores. `make help` lists the targets.

CARGO ?= cargo
TARGET_DIR := $(or $(CARGO_TARGET_DIR),target)
RELEASE_BIN := $(TARGET_DIR)/release
DEBUG_BIN := $(TARGET_DIR)/debug

.PHONY: help build release test unit golden golden-update lint bench demo lab lab-sim clean

help:
	@echo "make demo           the paper's calibration run on the built-in simulator"
	@echo "make test           unit, program and golden tests (what CI runs)"
	@echo "make lab-sim        the serial-port rate test against the simulator (pseudo-terminals)"
	@echo "make lab TABLE=DEV IMU=DEV PLAN=FILE   the rate test on real hardware"
	@echo "make lint           rustfmt check and clippy with warnings as errors"
	@echo "make bench          throughput and memory against a csv passthrough baseline"
	@echo "make golden         compare the golden cases in testdata/golden with their outputs"
	@echo "make golden-update  rewrite the golden outputs, for review with git diff"

# The programs, built exactly as `cargo test` builds them (same features, same artifacts), so
# that `make test` compiles the workspace once.
build:
	$(CARGO) test --workspace --no-run

release:
	$(CARGO) build --release --workspace --bins

test: unit golden

unit:
	$(CARGO) test --workspace

golden: build
	bash pipelines/golden.sh check $(DEBUG_BIN)

golden-update: build
	bash pipelines/golden.sh update $(DEBUG_BIN)

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings

bench: release
	$(RELEASE_BIN)/gyrocal-bench $(RELEASE_BIN) $(BENCH_ROWS)

demo: build
	bash pipelines/demo.sh $(DEBUG_BIN) $(RUN)

# A rate test on real hardware: make lab TABLE=/dev/ttyS0 IMU=/dev/ttyUSB0 PLAN=plan.toml
LAB_RUN ?= runs/lab-$(shell date +%Y%m%d-%H%M%S)
lab: build
	@test -n "$(TABLE)" -a -n "$(IMU)" -a -n "$(PLAN)" || { echo "usage: make lab TABLE=DEV IMU=DEV PLAN=FILE"; exit 2; }
	bash pipelines/lab.sh $(DEBUG_BIN) $(TABLE) $(IMU) $(PLAN) $(LAB_RUN)

# The same over pseudo-terminals against the simulator.
lab-sim: build
	bash pipelines/lab-sim.sh $(DEBUG_BIN) $(RUN)

clean:
	$(CARGO) clean
