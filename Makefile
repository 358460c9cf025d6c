# svrbench: `make setup`, `make test`, `make bench`.
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
# Debian packages: LLVM 19 for mitsuba's llvm_ad_rgb, OSMesa/EGL for pyrender, libusb for open3d,
# chromium + its driver for the browser tests of the report and the app.
APT_PACKAGES := libllvm19 libosmesa6 libusb-1.0-0 libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libopengl0 chromium chromium-driver

# `make test` and `make bench` set up first when $(STAMP) is missing or older than pyproject.toml or this
# Makefile (a fresh clone, a changed dependency); `make setup` always runs and renews the stamp.
STAMP := $(VENV)/.svrbench-setup

.PHONY: setup test bench bench-default-report bench-metta-run bench-metta clean train-base train-pifu train-depth

$(STAMP): pyproject.toml Makefile
	@echo "$(STAMP) is missing or older than pyproject.toml / Makefile: running make setup first"
	@$(MAKE) --no-print-directory setup

setup:
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PACKAGES); \
	else echo "not root: install these Debian packages yourself: $(APT_PACKAGES)"; fi
	python3 -m venv $(VENV)
	# torch first, pinned to the CPU build (a looser pin pulls a multi-GB CUDA build).
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e '.[test]'
	# pyrender pins PyOpenGL 3.1.0, whose OSMesa import fails; 3.1.10 works (pip check will complain).
	$(PIP) install -q PyOpenGL==3.1.10
	$(PY) -c "import svrbench.bench, svrbench.metrics, svrbench.methods, svrbench.datasets, svrbench.reports"
	@touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

# The default set x 4 methods x 5 protocols and its table; then, side by side (make -j2, each part's output
# printed when it ends), the default run's report and MeTTA on a stated 1-item subset with its table; then
# MeTTA's report. The two middle parts read and write different run folders; side by side they fill each
# other's idle core (the report's one-process stages, MeTTA's start-up): BENCHMARKS.md, `make bench`.
bench: $(STAMP)
	$(VENV)/bin/svrbench run bench/configs/default.toml
	$(VENV)/bin/svrbench table runs/default
	@$(MAKE) --no-print-directory -j2 --output-sync=target bench-default-report bench-metta-run
	$(VENV)/bin/svrbench report runs/bench_metta

bench-default-report:
	$(VENV)/bin/svrbench report runs/default

bench-metta-run:
	$(VENV)/bin/svrbench run bench/configs/bench_metta.toml
	$(VENV)/bin/svrbench table runs/bench_metta

# MeTTA (CPU preset) on a stated 3-item subset, beside its hull1v initialisation.
bench-metta:
	$(VENV)/bin/svrbench run bench/configs/metta.toml
	$(VENV)/bin/svrbench table runs/metta

# Reproduce the shipped learned model (methods/learned/weights/occnet-procedural-ours.*) from scratch:
# 3,200 procedural shapes (200 held out), 16 epochs, one torch thread (two OpenMP threads spin against other
# jobs on a shared 2-core machine; one is faster there): ~10 min data + ~20-30 min training.
train-base:
	$(PY) -m svrbench.methods.learned.train --id occnet-procedural-ours --shapes 3200 --held-out 200 --epochs 16 --dec-channels 64 --target any --seed 0 --threads 1

# Reproduce the pixel-aligned implicit model (methods/learned/weights/pifu-procedural-ours.*) from scratch:
# the same 3,200 procedural views with 6,144 labelled query points each (~3 min), 48 epochs, one torch thread.
train-pifu:
	$(PY) -m svrbench.methods.learned.pifu_train --id pifu-procedural-ours --shapes 3200 --held-out 200 --epochs 48 --batch 16 --points 1024 --uniform-share 0.5 --lr 2e-3 --seed 0 --threads 1

# Reproduce the two-depth silhouette model (methods/learned/weights/depthhull-procedural-ours.*) from scratch:
# 6,400 procedural views (200 held out) with each crop pixel's near / far surface depth (~10 min), 15 epochs, one torch
# thread (42-56 min in all on the shared 2-core box; 3,200 x 30 until session 19: BENCHMARKS.md).
train-depth:
	$(PY) -m svrbench.methods.learned.depth_train --id depthhull-procedural-ours --shapes 6400 --held-out 200 --epochs 15 --batch 16 --width 24 --lr 2e-3 --seed 0 --threads 1

clean:
	rm -rf runs .pytest_cache
