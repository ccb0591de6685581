# Two commands do everything on a fresh Debian 12 machine: `make demo` and `make test`.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_ARGS ?=

.PHONY: all deps configure build demo test bench fuzz sanitize clean
FUZZ_SECONDS ?= 60

all: build

deps:
	bash scripts/install-deps.sh

$(BUILD)/CMakeCache.txt:
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_ARGS)

configure: deps $(BUILD)/CMakeCache.txt

build: configure
	cmake --build $(BUILD) -j $(JOBS)

# The demo needs only the octbench binary: tests and benchmarks are built by `make test`.
demo: configure
	cmake --build $(BUILD) -j $(JOBS) --target octbench
	bash scripts/demo.sh $(BUILD)

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

bench: build
	$(BUILD)/bench/octbench_bench

# libFuzzer targets and the Catch2 tests under ASan + UBSan (clang, build-fuzz/; docs/security.md)
fuzz: deps
	bash scripts/fuzz.sh build
	bash scripts/fuzz.sh run $(FUZZ_SECONDS)

sanitize: deps
	bash scripts/fuzz.sh build
	bash scripts/fuzz.sh tests

clean:
	rm -rf $(BUILD) build-fuzz
