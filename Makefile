# gyrocal: the lab runs and the developer chores. `make help` lists the targets.

CARGO ?= cargo
RELEASE_BIN := target/release
DEBUG_BIN := target/debug

.PHONY: help build release test unit golden golden-update lint bench demo clean

help:
	@echo "make demo           the paper's calibration run on the built-in simulator"
	@echo "make test           unit, program and golden tests (what CI runs)"
	@echo "make lint           rustfmt check and clippy with warnings as errors"
	@echo "make bench          throughput and memory against a csv passthrough baseline"
	@echo "make golden         compare the golden cases in testdata/golden with their outputs"
	@echo "make golden-update  rewrite the golden outputs, for review with git diff"

build:
	$(CARGO) build --workspace --bins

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

clean:
	$(CARGO) clean
