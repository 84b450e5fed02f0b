# gyrocal: the lab runs and the developer chores. `make help` lists the targets.

CARGO ?= cargo
TARGET_DIR := $(or $(CARGO_TARGET_DIR),target)
RELEASE_BIN := $(TARGET_DIR)/release
DEBUG_BIN := $(TARGET_DIR)/debug

.PHONY: help build release install install-bins uninstall test unit golden golden-update lint bench demo lab lab-sim clean

help:
	@echo "make install PREFIX=~/.local   build the release programs and install them with their"
	@echo "                    man pages and bash, zsh and fish completions (default /usr/local)"
	@echo "make uninstall PREFIX=...      remove what make install put there"
	@echo "make demo           the paper's calibration run on the built-in simulator"
	@echo "make test           unit, program and golden tests (what CI runs)"
	@echo "make lab-sim        the serial-port rate test against the simulator (pseudo-terminals)"
	@echo "make lab TABLE=DEV IMU=DEV PLAN=FILE   the rate test on real hardware"
	@echo "make lint           rustfmt check and clippy with warnings as errors"
	@echo "make bench          throughput and memory against a csv passthrough baseline, into docs/benchmarks.md"
	@echo "make golden         compare the golden cases in testdata/golden with their outputs"
	@echo "make golden-update  rewrite the golden outputs, for review with git diff"

# The programs, built exactly as `cargo test` builds them (same features, same artifacts), so
# that `make test` compiles the workspace once.
build:
	$(CARGO) test --workspace --no-run

release:
	$(CARGO) build --release --workspace --bins

# The programs, their manual pages and completions, each made by the program itself from the
# definition that parses its flags (GYROCAL_GENERATE, see gyrocal-cli), so none can go stale.
PREFIX ?= /usr/local
PROGRAMS := $(notdir $(wildcard bins/*))
BIN_DIR ?= $(RELEASE_BIN)
DEST := $(DESTDIR)$(PREFIX)
SHARE := $(DEST)/share
COMPLETIONS := $(SHARE)/bash-completion/completions $(SHARE)/zsh/site-functions $(SHARE)/fish/vendor_completions.d

install: release
	$(MAKE) install-bins BIN_DIR=$(RELEASE_BIN)

# The pages and scripts are made in a scratch folder first and then installed, so that an
# installed file is replaced whole or not at all.
install-bins:
	install -d $(DEST)/bin $(SHARE)/man/man1 $(COMPLETIONS)
	set -e; stage=$$(mktemp -d); trap 'rm -rf "$$stage"' EXIT; for p in $(PROGRAMS); do \
		GYROCAL_GENERATE=man $(BIN_DIR)/$$p > $$stage/$$p.1; \
		GYROCAL_GENERATE=bash $(BIN_DIR)/$$p > $$stage/$$p.bash; \
		GYROCAL_GENERATE=zsh $(BIN_DIR)/$$p > $$stage/_$$p; \
		GYROCAL_GENERATE=fish $(BIN_DIR)/$$p > $$stage/$$p.fish; \
		install -m 755 $(BIN_DIR)/$$p $(DEST)/bin/$$p; \
		install -m 644 $$stage/$$p.1 $(SHARE)/man/man1/$$p.1; \
		install -m 644 $$stage/$$p.bash $(SHARE)/bash-completion/completions/$$p; \
		install -m 644 $$stage/_$$p $(SHARE)/zsh/site-functions/_$$p; \
		install -m 644 $$stage/$$p.fish $(SHARE)/fish/vendor_completions.d/$$p.fish; \
	done
	@echo "installed $(words $(PROGRAMS)) programs into $(DEST)/bin (put it on PATH), man pages into $(SHARE)/man"

uninstall:
	for p in $(PROGRAMS); do \
		rm -f $(DEST)/bin/$$p $(SHARE)/man/man1/$$p.1 $(SHARE)/bash-completion/completions/$$p \
			$(SHARE)/zsh/site-functions/_$$p $(SHARE)/fish/vendor_completions.d/$$p.fish; \
	done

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

# The figures go to docs/benchmarks.md (bench/doc.sh), whole or not at all.
bench: release
	bash -o pipefail -c '$(RELEASE_BIN)/gyrocal-bench $(RELEASE_BIN) $(BENCH_ROWS) | tee $(TARGET_DIR)/bench.txt'
	bash bench/doc.sh $(TARGET_DIR)/bench.txt > docs/benchmarks.md.tmp
	mv docs/benchmarks.md.tmp docs/benchmarks.md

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
