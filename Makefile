# Two commands matter: `make demo` and `make test`. Both set everything up first.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUT     ?= out

.PHONY: demo test setup browser bench fuzz docs clean

# pip >= 22.3 (editable pyproject installs; `pip --python`, used by tests/installed_wheel.py):
# upgraded only when the venv's own is older, not reinstalled on every fresh venv.
# pip byte-compiles what it installs one file after another (about 80 s of a 2-minute setup
# here); `compileall -j 0` compiles the same files on every core in half that time, and this
# checkout's own packages too (where PYTHONDONTWRITEBYTECODE is set, as on this machine, every
# process would otherwise compile them again: about 1 s per process). Its exit status is
# ignored, as pip ignores it: torch ships test files in newer Python syntax.
$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet 'pip>=22.3'
	$(BIN)/pip install --quiet --no-compile -e '.[dask,study,ssfid,test,docs]'
	$(BIN)/python -m compileall -q -j 0 "$$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_path("purelib"))')" \
	  shape_grading metrics distortions meshinput > /dev/null 2>&1 || true
	touch $(STAMP)

setup: $(STAMP)

# Debian's Chromium for the real-browser test (root on this machine; skipped where apt is absent).
browser:
	@if [ ! -x /usr/bin/chromium ]; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver; \
	  else echo "browser: cannot install chromium here (needs root and apt-get); the browser test will skip"; fi; \
	fi

demo: $(STAMP)
	$(BIN)/shape-grading run --profile default --out $(OUT)/default

# Two pytest workers on two cores: one BLAS thread each, or they oversubscribe the machine;
# loadgroup keeps the tests of the one installed-wheel run on one worker (tests/conftest.py).
# The plugins are named, not autoloaded: for an autoloaded plugin pytest assertion-rewrites every
# module of its distribution (all of hypothesis and anyio), in every worker, about 1.7 s of CPU.
test: $(STAMP) browser
	PYTEST_DISABLE_PLUGIN_AUTOLOAD=1 OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 \
	  $(BIN)/python -m pytest -p xdist -p _hypothesis_pytestplugin -n 2 -q --dist loadgroup

# The documentation site in $(OUT)/site (mkdocs.yml: docs/ and the API reference); make test builds
# it too, into a temporary folder.
docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir $(OUT)/site

# Every benchmark (benchmarks/bench_*.py) in turn, then one summary (also in $(OUT)/bench/summary.md).
bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py --out $(OUT)/bench

# The long fuzz run of the mesh loader (make test runs a short one): FUZZ_EXAMPLES inputs or
# FUZZ_SECONDS, whichever ends first; a tally of every outcome, findings' inputs in $(OUT)/fuzz.
FUZZ_EXAMPLES ?= 100000
FUZZ_SECONDS  ?= 3600
FUZZ_SEED     ?= 0
fuzz: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(BIN)/python benchmarks/fuzz_loader.py --examples $(FUZZ_EXAMPLES) \
	  --max-seconds $(FUZZ_SECONDS) --seed $(FUZZ_SEED) --keep $(OUT)/fuzz

clean:
	rm -rf $(OUT) .pytest_cache
