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
	@echo "make bench          throughput and memory against a csv passthrough baseline (builds"
	@echo "                    gyro-apply at $(THEN_REV) once, for issue 15's comparison)"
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

# Issue 15 compares gyro-apply's two-file pass with "today's gyro-only pass": gyro-apply as it
# was when the issue was filed (THEN_REV, the parent of the first gyro-magfit commit), built
# once from the repository's history into target/then. Without that history (a shallow clone)
# the bench runs without the comparison.
THEN_REV := 190d3b7
THEN := $(TARGET_DIR)/then
THEN_APPLY := $(THEN)/target/release/gyro-apply

$(THEN_APPLY):
	rm -rf $(THEN)/src && mkdir -p $(THEN)/src
	if git cat-file -e $(THEN_REV)^{commit} 2>/dev/null; then \
		{ git archive $(THEN_REV) | tar -x -C $(THEN)/src && \
		$(CARGO) build --release -q -p gyro-apply --manifest-path $(THEN)/src/Cargo.toml --target-dir $(THEN)/target; } || \
		echo "bench: gyro-apply at $(THEN_REV) did not build: no comparison with issue 15's gyro-only pass"; \
	else echo "bench: commit $(THEN_REV) is not in this clone: no comparison with issue 15's gyro-only pass"; fi

bench: release $(THEN_APPLY)
	GYROCAL_BENCH_THEN=$$(test -x $(THEN_APPLY) && echo $(THEN_APPLY)) \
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
