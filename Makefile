# elmcal: two commands set everything up on a fresh Debian machine.
#   make demo   install what is missing, build, run the main job on the built-in NS 12-1.85
#   make test   the same set-up, then ctest (C++) and pytest (Python)
# Second runs are incremental: nothing is reinstalled unless its inputs changed.

SHELL    := /bin/bash
.SHELLFLAGS := -o pipefail -c
PYTHON   ?= python3
VENV     := .venv
VPY      := $(VENV)/bin/python
STAMPS   := .stamps
CPP_BUILD := build/cpp
JOBS     ?= 2
DEB_PKGS := g++ make python3-venv python3-dev libeigen3-dev liborocos-kdl-dev liburdfdom-dev libgtest-dev nlohmann-json3-dev
PY_TOOLS := pip scikit-build-core pybind11 cmake ninja
SOURCES  := VERSION $(shell find cpp python data tests/cpp benchmarks/cpp examples cmake -type f \( -name '*.cpp' -o -name '*.hpp' -o -name '*.in' -o -name '*.py' -o -name '*.pyi' -o -name '*.urdf' -o -name '*.csv' -o -name 'CMakeLists.txt' -o -name '*.cmake' -o -name '*.toml' -o -name '*.j2' \) 2>/dev/null) CMakeLists.txt pyproject.toml

.PHONY: demo test bench deps python cpp cpp-all clean stubs fuzz sanitize sanitize-ci

# A line per stage, so that a long build is seen to be working: $(call say,what)
comma := ,
say = @printf '\n== make %s: %s\n' "$@" "$(1)"
.DEFAULT_GOAL := demo

DEMO_OUT ?= demo-out
IPA      ?= ../shared/data/ipa_ur10_landgraf2021

EL := $(VENV)/bin/elmcal
CTL := $(CPP_BUILD)/cpp/tools/elmcal-controller

# The whole story: kinematics check -> thesis study -> simulate -> fit -> evaluate
# -> Krypton validation (closed loop) -> ISO 9283 -> controller loop.
demo: python cpp
	$(call say,the demo: elmcal on the built-in robots and twins (outputs in $(DEMO_OUT)/))
	@mkdir -p $(DEMO_OUT)
	$(EL) demo
	$(EL) thesis --seeds 20 --plots $(DEMO_OUT)/thesis
	$(EL) simulate --twin realistic --poses 150 --dropout 0.25 --seed 1 -o $(DEMO_OUT)/identification.csv
	$(EL) fit $(DEMO_OUT)/identification.csv -o $(DEMO_OUT)/model.json --robot ns12-185
	$(EL) simulate --twin realistic --poses 50 --seed 2 -o $(DEMO_OUT)/validation.csv
	$(EL) evaluate $(DEMO_OUT)/model.json $(DEMO_OUT)/validation.csv
	$(EL) validate --twin thesis --plots $(DEMO_OUT)
	$(EL) validate --twin realistic --plots $(DEMO_OUT) --model $(DEMO_OUT)/validate-model.json
	$(EL) iso9283 --twin realistic --model $(DEMO_OUT)/model.json
	$(EL) export-pdl $(DEMO_OUT)/model.json $(DEMO_OUT)/validation.csv -o $(DEMO_OUT)/compensated.pdl
	$(CTL) --robot ns12-185 --model $(DEMO_OUT)/model.json --targets $(DEMO_OUT)/validation.csv \
	  --cycle-ms 2 --output $(DEMO_OUT)/controller-commands.csv
	$(EL) simulate --robot ur10 --poses 2000 --seed 1 -o $(DEMO_OUT)/ur10_twin_identification.csv
	$(EL) simulate --robot ur10 --poses 200 --seed 2 -o $(DEMO_OUT)/ur10_twin_validation.csv
	$(EL) calibrate $(DEMO_OUT)/ur10_twin_identification.csv --robot ur10 --quiet -o $(DEMO_OUT)/ur10_twin_calibration.json
	$(EL) evaluate $(DEMO_OUT)/ur10_twin_calibration.json $(DEMO_OUT)/ur10_twin_validation.csv
	$(EL) report $(DEMO_OUT)/ur10_twin_calibration.json $(DEMO_OUT)/ur10_twin_validation.csv -o $(DEMO_OUT)/report-ur10-twin
	$(CTL) --model $(DEMO_OUT)/ur10_twin_calibration.json --targets $(DEMO_OUT)/ur10_twin_validation.csv \
	  --cycle-ms 2 --output $(DEMO_OUT)/ur10-controller-commands.csv
	@if [ -d $(IPA) ]; then \
	  $(EL) convert --from ipa $(IPA)/Series_B/measurements_joint_configurations.csv -o $(DEMO_OUT)/ipa_B.csv && \
	  $(EL) calibrate $(DEMO_OUT)/ipa_B.csv --robot ur10 --tool-start 0,0,109 -o $(DEMO_OUT)/ur10_calibration_B.json \
	    --urdf $(DEMO_OUT)/ur10_calibrated_B.urdf --report $(DEMO_OUT)/report-ipa-B --quiet && \
	  $(EL) convert --from ipa $(IPA)/Series_A/measurements_grid.csv -o $(DEMO_OUT)/ipa_A.csv && \
	  $(EL) evaluate $(DEMO_OUT)/ur10_calibration_B.json $(DEMO_OUT)/ipa_A.csv --reregister 31 && \
	  $(EL) report $(DEMO_OUT)/ur10_calibration_B.json $(DEMO_OUT)/ipa_A.csv --reregister 31 -o $(DEMO_OUT)/report-ipa-B-on-A; \
	else echo "(IPA UR10 data not found at $(IPA): real-data calibration skipped)"; fi
	@echo "demo outputs in $(DEMO_OUT)/: plots, model, measurements, PDL2 program, controller commands, the UR10 twin's"
	@echo "  calibration$$([ -d $(IPA) ] && echo ' and the IPA calibration of Series B') and the calibration reports"
	@echo "  ($$(ls -d $(DEMO_OUT)/report-*/ | tr '\n' ' ')). Next: calibrate your own robot (README, 'Calibrate your own robot'),"
	@echo "  or 'make test' for the tests."

test: cpp-all $(STAMPS)/deb-test $(STAMPS)/test-extras
	$(call say,the C++ tests (ctest$(comma) both cores))
	cd $(CPP_BUILD) && ctest --output-on-failure -j$(JOBS)
	$(call say,the Python tests (pytest$(comma) both cores))
	ELMCAL_TEST_ARTEFACTS=$(abspath build/test-artefacts) $(VPY) -m pytest -q -n $(JOBS)

bench: cpp-all
	$(CPP_BUILD)/benchmarks/cpp/elmcal-bench-kinematics
	$(VPY) benchmarks/bench_kinematics.py
	$(CPP_BUILD)/benchmarks/cpp/elmcal-bench-elm
	$(VPY) -m pip install -q hpelm && $(VPY) benchmarks/bench_elm.py
	$(CPP_BUILD)/benchmarks/cpp/elmcal-bench-compensator
	@if [ -d $(IPA) ]; then \
	  $(EL) convert --from ipa $(IPA)/Series_A/measurements_grid.csv -o build/bench-ipa-A.csv >/dev/null && \
	  $(EL) calibrate build/bench-ipa-A.csv --robot ur10 --tool-start 0,0,109 --quiet -o build/bench-calA.json && \
	  $(CPP_BUILD)/benchmarks/cpp/elmcal-bench-calibration build/bench-calA.json 5000; fi
	$(EL) simulate --twin thesis --poses 800 -o build/bench-id.csv >/dev/null
	$(EL) fit build/bench-id.csv -o build/bench-model-20.json --hidden 20 --robot ns12-185 >/dev/null
	$(EL) simulate --twin thesis --poses 5000 --seed 9 -o build/bench-targets.csv >/dev/null
	$(CTL) --robot ns12-185 --model build/bench-model-20.json --targets build/bench-targets.csv --cycle-ms 0.4 \
	  --twin thesis --output build/bench-commands.csv
	$(VPY) benchmarks/bench_identification.py --data $(IPA)
	$(VPY) benchmarks/ipa_report.py --data $(IPA)
	$(VPY) benchmarks/bench_report.py --data $(IPA)
	$(VPY) benchmarks/bench_other_robots.py

deps: $(STAMPS)/deb

# Debian packages: installed only when missing (apt-get as root, else sudo).
# $(call install_debs,PACKAGES): install those of PACKAGES that are missing (apt-get as root, else sudo).
define install_debs
	@mkdir -p $(STAMPS)
	@missing=$$(for p in $(1); do dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "Installing Debian packages: $$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif command -v sudo >/dev/null; then SUDO=sudo; \
	  else echo "error: need root (or sudo) to install: $$missing" >&2; exit 1; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi
	@touch $@
endef

$(STAMPS)/deb:
	$(call say,Debian packages (installed only where missing))
	$(call install_debs,$(DEB_PKGS))

# clang's sanitizer and libFuzzer runtimes are a separate package (a Recommends, which
# --no-install-recommends leaves out); Debian 12's clang is 14.
CLANG_RT ?= libclang-rt-14-dev
$(STAMPS)/deb-clang: $(STAMPS)/deb
	$(call install_debs,clang $(CLANG_RT))

# The report test opens the HTML in a real headless browser.
$(STAMPS)/deb-test: $(STAMPS)/deb
	$(call say,chromium for the report's browser test)
	$(call install_debs,chromium)

$(STAMPS)/venv: $(STAMPS)/deb
	$(call say,the Python environment $(VENV))
	@mkdir -p $(STAMPS)
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade $(PY_TOOLS)
	@touch $@

# The test extra of pyproject.toml (one list, there), for make test only.
$(STAMPS)/test-extras: $(STAMPS)/venv pyproject.toml
	$(call say,the test tools (pyproject.toml's test extra))
	$(VPY) -m pip install -q $$($(VPY) -c "import tomllib; print(' '.join(repr(r) for r in tomllib.load(open('pyproject.toml', 'rb'))['project']['optional-dependencies']['test']))" | tr -d "'")
	@touch $@

# One build of the C++ core for everything, build/cpp: pip (scikit-build-core) configures and builds
# the library, the bindings and the controller (what the demo runs) and installs the Python package
# from them; make test adds the tests, benchmarks and examples to the same tree (cpp-all), and ctest
# runs in it. The build's progress ([n/N]) is shown, its whole log kept in $(BUILD_LOG). Incremental:
# rebuilt only when a source changed.
BUILD_LOG := build/pip-install.log
PY_BUILD_OPTS := -C build-dir=$(CPP_BUILD) -C cmake.define.ELMCAL_BUILD_TOOLS=ON -C build.verbose=false
$(STAMPS)/python: $(STAMPS)/venv $(SOURCES)
	$(call say,the C++ core$(comma) the Python bindings and the controller (build/cpp; the whole log in $(BUILD_LOG)))
	@mkdir -p build
	@$(VPY) -m pip install -v --no-build-isolation $(PY_BUILD_OPTS) . 2>&1 | tee $(BUILD_LOG) \
	  | { grep --line-buffered -E '^ *\[[0-9]+/[0-9]+\]|error:' || true; } \
	  || { echo "the build failed: see $(BUILD_LOG)"; exit 1; }
	@touch $@

python: $(STAMPS)/python

# The library, bindings and controller: built by the step above; ninja checks it is current.
cpp: $(STAMPS)/python
	$(VENV)/bin/cmake --build $(CPP_BUILD) -j$(JOBS)

# ... and the C++ tests, fuzz drivers, benchmarks and examples, in the same tree.
cpp-all: $(STAMPS)/python
	$(call say,the C++ tests$(comma) fuzz drivers$(comma) benchmarks and examples (build/cpp))
	@$(VENV)/bin/cmake -S . -B $(CPP_BUILD) -DELMCAL_BUILD_TESTS=ON -DELMCAL_BUILD_FUZZERS=ON \
	  -DELMCAL_BUILD_BENCHMARKS=ON -DELMCAL_BUILD_EXAMPLES=ON > /dev/null
	$(VENV)/bin/cmake --build $(CPP_BUILD) -j$(JOBS)

# Type stubs of the compiled module (committed; tests check they name every binding).
stubs: python
	$(VPY) -m pip install -q pybind11-stubgen
	rm -rf build/stubs && $(VENV)/bin/pybind11-stubgen elmcal._core -o build/stubs
	{ echo '# Generated by `make stubs` (pybind11-stubgen elmcal._core); do not edit by hand.'; \
	  cat build/stubs/elmcal/_core/__init__.pyi; } > python/elmcal/_core.pyi

# AddressSanitizer + UndefinedBehaviorSanitizer (GCC): the whole C++ suite (gtests, the controller,
# the bounded fuzz drivers) and the whole pytest suite against a sanitized elmcal._core (the
# installed package with its extension swapped, the ASan runtime preloaded into Python).
# SANITIZE_PYTEST=0 skips the pytest half; .ci/run runs `make sanitize-ci` (see below).
SAN_BUILD := build/sanitize
SAN_FLAGS := -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
SAN_ENV   := ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:detect_stack_use_after_return=1 \
             UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
SANITIZE_PYTEST ?= 1
SAN_TARGETS ?=
SAN_CTEST ?= -E '^consumer_'  # the consumer project links the library without the sanitizer runtime
sanitize: python
	$(VENV)/bin/cmake -S . -B $(SAN_BUILD) -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS="$(SAN_FLAGS)" \
	  -DELMCAL_BUILD_TESTS=ON -DELMCAL_BUILD_TOOLS=ON -DELMCAL_BUILD_FUZZERS=ON \
	  -DELMCAL_BUILD_PYTHON=$(if $(filter 1,$(SANITIZE_PYTEST)),ON,OFF) -DPython_EXECUTABLE=$(abspath $(VPY)) \
	  -Dpybind11_DIR=$$($(VPY) -m pybind11 --cmakedir) >/dev/null
	$(VENV)/bin/cmake --build $(SAN_BUILD) -j$(JOBS) $(SAN_TARGETS)
	cd $(SAN_BUILD) && $(SAN_ENV) ctest --output-on-failure -j$(JOBS) $(SAN_CTEST)
	@if [ "$(SANITIZE_PYTEST)" = 1 ]; then \
	  site=$$($(VPY) -c 'import elmcal, pathlib; print(pathlib.Path(elmcal.__file__).parent)'); \
	  rm -rf $(SAN_BUILD)/py && mkdir -p $(SAN_BUILD)/py && cp -r $$site $(SAN_BUILD)/py/ && \
	  cp $(SAN_BUILD)/_core*.so $(SAN_BUILD)/py/elmcal/ && \
	  echo "pytest against the sanitized elmcal._core ($(SAN_BUILD)/py)" && \
	  PYTHONPATH=$(abspath $(SAN_BUILD)/py) LD_PRELOAD="$$(gcc -print-file-name=libasan.so) $$(gcc -print-file-name=libubsan.so)" \
	    $(SAN_ENV) $(VPY) -m pytest -q -p no:cacheprovider; \
	fi

# The reduced set .ci/run runs (the whole of `make sanitize` takes 26 min here with the sanitized build
# partly current, more from scratch): the library and
# the parsers' fuzz drivers under ASan + UBSan, each over its corpus and 3000 mutants.
sanitize-ci:
	$(MAKE) sanitize SANITIZE_PYTEST=0 SAN_TARGETS="--target fuzz_calibration_json --target fuzz_calibration_meaning --target fuzz_urdf --target fuzz_targets" \
	  SAN_CTEST="-R ^fuzz_"

# Coverage-guided fuzzing of the C++ parsers (model/calibration JSON, URDF, controller targets):
# libFuzzer (clang) under AddressSanitizer + UBSan, FUZZ_RUNS executions per parser, starting from
# the kept corpus tests/fuzz/corpus/ (new inputs go to build/fuzz/work/, crashes to build/fuzz/).
FUZZ_BUILD := build/fuzz
FUZZ_RUNS  ?= 100000
FUZZERS    := calibration_json calibration_meaning urdf targets
fuzz: $(STAMPS)/deb-clang python
	$(VENV)/bin/cmake -S . -B $(FUZZ_BUILD) -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer" \
	  -DELMCAL_BUILD_TESTS=OFF -DELMCAL_BUILD_TOOLS=OFF -DELMCAL_BUILD_FUZZERS=ON -DELMCAL_LIBFUZZER=ON >/dev/null
	$(VENV)/bin/cmake --build $(FUZZ_BUILD) -j$(JOBS) $(addprefix --target fuzz_,$(FUZZERS))
	@for t in $(FUZZERS); do mkdir -p $(FUZZ_BUILD)/work/$$t; log=$(FUZZ_BUILD)/fuzz_$$t.log; \
	  if ! $(FUZZ_BUILD)/tests/fuzz/fuzz_$$t $(FUZZ_BUILD)/work/$$t tests/fuzz/corpus/$$t -runs=$(FUZZ_RUNS) \
	    -max_len=65536 -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 -artifact_prefix=$(FUZZ_BUILD)/ \
	    >$$log 2>&1; then tail -40 $$log; echo "fuzz_$$t: FAILED (input in $(FUZZ_BUILD)/crash-*)"; exit 1; fi; \
	  echo "fuzz_$$t: $$(grep -E '^stat::number_of_executed_units' $$log | tr -dc 0-9) executions, no crash," \
	    "$$(grep -E '^stat::peak_rss_mb' $$log | tr -dc 0-9) MB peak ($$log)"; done
	ELMCAL_HYPOTHESIS_PROFILE=fuzz $(VPY) -m pytest -q -p no:cacheprovider tests/python/test_fuzz_readers.py

clean:
	rm -rf build $(STAMPS)
