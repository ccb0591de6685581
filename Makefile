# Two commands do everything on a fresh Debian 12 machine: `make demo` and `make test`.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_ARGS ?=

.PHONY: all deps configure build demo test bench fuzz sanitize format-check tidy clean example-plugins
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

# The example plugins (plain CNN, DenseNet3D) built against this build, as the tests build them:
# suites/real/needle.toml loads $(BUILD)/densenet3d-plugin/octbench_densenet3d.so
example-plugins: build
	cmake --build $(BUILD) --target example-plugins

bench: build
	$(BUILD)/bench/octbench_bench

# libFuzzer targets and the Catch2 tests under ASan + UBSan (clang, build-fuzz/; docs/security.md)
fuzz: deps
	bash scripts/fuzz.sh build
	bash scripts/fuzz.sh run $(FUZZ_SECONDS)

sanitize: deps
	bash scripts/fuzz.sh build
	bash scripts/fuzz.sh tests

# Every C++ file clang-format clean, and the core / plugins / cli layering (docs/architecture.md).
format-check:
	bash scripts/check-format.sh
	bash scripts/check-layering.sh .

# clang-tidy with the repo's .clang-tidy over the project's own sources (slow).
tidy: configure
	cmake -S . -B $(BUILD) -DCMAKE_EXPORT_COMPILE_COMMANDS=ON >/dev/null
	git ls-files 'harness/*.cpp' 'plugins/*.cpp' | grep -v examples | xargs -P $(JOBS) -n 4 clang-tidy -p $(BUILD) --quiet

clean:
	rm -rf $(BUILD) build-fuzz
