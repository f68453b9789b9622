# Two commands do all the set-up on a fresh Debian machine:
#   make demo   installs what is missing, then builds, traces and pictures the bundled bunny
#   make test   installs what is missing, then runs the C++ tests, the C++ tests again under
#               AddressSanitizer + UndefinedBehaviorSanitizer, again built for the baseline
#               x86-64 instruction set (no AVX: the portable code paths), the libFuzzer targets
#               for FUZZ_RUNS inputs each (clang, AddressSanitizer + UBSan), the Python tests, and
#               the web viewer's browser test (headless Chromium)
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
JOBS ?= $(shell nproc)
APT_PACKAGES := cmake ninja-build g++ pkg-config libtbb-dev libembree-dev libgtest-dev python3-dev python3-venv
PY_BUILD := scikit-build-core nanobind
PY_TEST := pytest hypothesis ruff "dask[distributed]" tomli-w
VIEWER_SOURCES := $(wildcard viewer/src/*) viewer/index.html viewer/vite.config.js viewer/package-lock.json

.PHONY: demo test test-cpp test-asan test-portable test-fuzz test-python test-viewer install system system-node system-browser viewer \
	bench clean

demo: install
	$(VENV)/bin/bvhlab demo

test: test-cpp test-asan test-portable test-fuzz test-python test-viewer

# apt-install the Debian packages named in $(1) that are missing.
define apt_install
	@missing=""; for p in $(1); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi
endef

system:
	$(call apt_install,$(APT_PACKAGES))

system-node:
	$(call apt_install,$(if $(shell command -v npm),,nodejs npm))

system-fuzz:
	$(call apt_install,clang libfuzzer-14-dev)

system-browser:
	$(call apt_install,chromium)

# The viewer's page: three.js and Vite from npm (package-lock.json), built into viewer/dist.
viewer: viewer/dist/index.html

viewer/dist/index.html: $(VIEWER_SOURCES) | system-node
	cd viewer && npm ci --no-audit --no-fund --loglevel=error && npm run build --silent

$(PY): | system
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

install: system viewer $(PY)
	$(PY) -m pip install -q $(PY_BUILD) $(PY_TEST)
	$(PY) -m pip install -q --no-build-isolation .

test-cpp: system
	cmake -S . -B build/cpp -G Ninja -DCMAKE_BUILD_TYPE=Release -DBVHLAB_WERROR=ON
	cmake --build build/cpp -j $(JOBS)
	ctest --test-dir build/cpp --output-on-failure -j $(JOBS)
	@echo "installed package: find_package(bvhlab) from another project"
	cmake --install build/cpp --prefix build/prefix > /dev/null
	$(call consumer,build/prefix,build/consumer)
	@echo "the README's install commands, as a shared library, with GoogleTest out of reach"
	cmake -S . -B build/shared -G Ninja -DBVHLAB_SHARED=ON -DCMAKE_DISABLE_FIND_PACKAGE_GTest=ON > /dev/null
	cmake --build build/shared -j $(JOBS) > /dev/null
	cmake --install build/shared --prefix build/prefix-shared > /dev/null
	ls build/prefix-shared/lib*/libbvhlab.so* > /dev/null
	$(call consumer,build/prefix-shared,build/consumer-shared)

# Builds tests/consumer against the package installed under $(1), in $(2), and runs it.
define consumer
	cmake -S tests/consumer -B $(2) -G Ninja -DCMAKE_PREFIX_PATH=$(CURDIR)/$(1) > /dev/null
	cmake --build $(2) > /dev/null
	$(2)/consumer | grep -q "hit triangle 1 at t = 1"
	$(2)/consumer_spheres | grep -q ", 0 differ"
	$(2)/consumer_version | grep -qx "bvhlab $$(sed -n 's/^project(bvhlab VERSION \([0-9.]*\).*/\1/p' CMakeLists.txt)"
	@echo "consumer of $(1): ok"
endef

test-asan: system
	cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBVHLAB_WERROR=ON \
	  -DBVHLAB_SANITIZE=address,undefined
	cmake --build build/asan -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --test-dir build/asan --output-on-failure -j $(JOBS)

test-portable: system
	cmake -S . -B build/portable -G Ninja -DCMAKE_BUILD_TYPE=Release -DBVHLAB_WERROR=ON -DBVHLAB_NATIVE=OFF
	cmake --build build/portable -j $(JOBS)
	ctest --test-dir build/portable --output-on-failure -j $(JOBS)

# Each fuzz target runs from its committed corpus (tests/fuzz/corpus) and adds what it finds
# new to build/fuzz/corpus; a crash, a sanitizer report or a wrong answer fails the run (the
# input is saved under build/fuzz/). The seed and the number of runs are fixed, but the inputs
# a fuzzer tries next follow the coverage it sees, which differs between machines (the code is
# built for each one's instruction set) and a little from run to run, so each run explores a
# path of its own (FUZZ_SECONDS only caps the time; FUZZ_SEED=0 and a larger FUZZ_RUNS explore
# further).
FUZZ_SECONDS ?= 120
FUZZ_RUNS ?= 300000
FUZZ_SEED ?= 1
test-fuzz: system system-fuzz
	cmake -S . -B build/fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
	  -DBVHLAB_BUILD_TESTS=OFF -DBVHLAB_BUILD_FUZZ=ON -DBVHLAB_SANITIZE=address,undefined,fuzzer-no-link
	cmake --build build/fuzz -j $(JOBS)
	@for t in trace area load; do rm -rf build/fuzz/corpus/$$t; mkdir -p build/fuzz/corpus/$$t; \
	  echo "fuzz_$$t: $(FUZZ_RUNS) runs, seed $(FUZZ_SEED)"; \
	  build/fuzz/tests/fuzz/fuzz_$$t -seed=$(FUZZ_SEED) -runs=$(FUZZ_RUNS) -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
	    -artifact_prefix=build/fuzz/ build/fuzz/corpus/$$t tests/fuzz/corpus/$$t > build/fuzz/$$t.log 2>&1; \
	  status=$$?; grep -E "^Done|new_units_added|ERROR|SUMMARY|runtime error" build/fuzz/$$t.log; \
	  if [ $$status -ne 0 ]; then tail -40 build/fuzz/$$t.log; exit 1; fi; done

test-python: install
	$(PY) -m ruff check python bench tests
	$(PY) -m pytest -q

# The viewer in headless Chromium on the quickstart run (screenshots in build/viewer-test).
test-viewer: install system-browser
	$(VENV)/bin/bvhlab --quiet run experiments/quickstart.toml --out build/viewer-run --no-plots --force
	BVHLAB_RUN=build/viewer-run BVHLAB=$(VENV)/bin/bvhlab BVHLAB_ARTEFACTS=build/viewer-test \
	  node --test viewer/tests/

bench: install
	$(PY) bench/vs_embree.py
	$(PY) bench/files_and_fitting.py
	$(PY) bench/closest_cost.py
	$(PY) bench/closest_builds.py
	$(PY) bench/build_quality.py

clean:
	rm -rf build out viewer/dist
