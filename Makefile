# Two commands do all the set-up on a fresh Debian machine:
#   make demo   installs what is missing, then builds, traces and pictures the bundled bunny
#   make test   installs what is missing, then runs the C++ tests, the C++ tests again under
#               AddressSanitizer + UndefinedBehaviorSanitizer, and the Python tests
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
JOBS ?= $(shell nproc)
APT_PACKAGES := cmake ninja-build g++ pkg-config libtbb-dev libembree-dev libgtest-dev python3-dev python3-venv
PY_BUILD := scikit-build-core nanobind
PY_TEST := pytest hypothesis ruff "dask[distributed]"

.PHONY: demo test test-cpp test-asan test-python install system bench clean

demo: install
	$(VENV)/bin/bvhlab demo

test: test-cpp test-asan test-python

system:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(PY): | system
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

install: system $(PY)
	$(PY) -m pip install -q $(PY_BUILD) $(PY_TEST)
	$(PY) -m pip install -q --no-build-isolation .

test-cpp: system
	cmake -S . -B build/cpp -G Ninja -DCMAKE_BUILD_TYPE=Release -DBVHLAB_WERROR=ON
	cmake --build build/cpp -j $(JOBS)
	ctest --test-dir build/cpp --output-on-failure -j $(JOBS)
	@echo "installed package: find_package(bvhlab) from another project"
	cmake --install build/cpp --prefix build/prefix > /dev/null
	cmake -S tests/consumer -B build/consumer -G Ninja -DCMAKE_PREFIX_PATH=$(CURDIR)/build/prefix > /dev/null
	cmake --build build/consumer > /dev/null
	build/consumer/consumer | grep -q "hit triangle 1 at t = 1" && echo "consumer: ok"

test-asan: system
	cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBVHLAB_WERROR=ON \
	  -DBVHLAB_SANITIZE=address,undefined
	cmake --build build/asan -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --test-dir build/asan --output-on-failure -j $(JOBS)

test-python: install
	$(PY) -m ruff check python bench tests
	$(PY) -m pytest -q

bench: install
	$(PY) bench/vs_embree.py

clean:
	rm -rf build out
