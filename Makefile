# Loomlight — all set-up goes through these targets; .venv is created on first use.
SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV    ?= .venv
PY      := $(VENV)/bin/python
VENV311 ?= .venv311
PY311   := $(VENV311)/bin/python
VENV45  ?= .venv45
PY45    := $(VENV45)/bin/python

# Python 3.13 (bpy 5.3 needs exactly 3.13): from PATH, else from pyenv.
PYTHON313 ?= $(shell tools/find_python.sh 3.13)
# Python 3.11 (Blender 4.2-5.0): only for the backend's 3.11 test run.
PYTHON311 ?= $(shell tools/find_python.sh 3.11)

PRESET  ?= presets/plain-weave.toml
DEMO    ?= out/plain-weave.loom

.PHONY: help venv venv311 venv45 test-blender45 test test-backend test-backend-311 test-addon demo bench extension docs clean \
        assets gallery

help:
	@echo "make demo       bake $(PRESET) into $(DEMO) and write its contact sheet"
	@echo "make test       run the whole test suite (backend on 3.13 and 3.11, add-on through bpy)"
	@echo "make bench      print the benchmark figures (docs/benchmarks.md)"
	@echo "make extension  build and validate dist/loomlight-<version>-<platform>.zip"
	@echo "make assets     bake every shipped preset and write the asset library assets/Loomlight Cloth.blend"
	@echo "make docs       build the documentation site into build/site (strict: broken links fail)"
	@echo "make gallery    render the missing preset previews and garment pictures of docs/images (FORCE=1: all)"
	@echo "make venv       create .venv (Python 3.13, pinned requirements)"

$(VENV)/.installed: requirements.txt requirements-dev.txt
	@test -n "$(PYTHON313)" || { echo "error: Python 3.13 not found on PATH or through pyenv" >&2; exit 2; }
	test -x $(PY) || $(PYTHON313) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-dev.txt
	touch $@

$(VENV311)/.installed: requirements.txt Makefile
	@test -n "$(PYTHON311)" || { echo "error: Python 3.11 not found on PATH or through pyenv" >&2; exit 2; }
	test -x $(PY311) || $(PYTHON311) -m venv $(VENV311)
	$(PY311) -m pip install --quiet --upgrade pip
	$(PY311) -m pip install --quiet -r requirements.txt pytest==9.2.0 hypothesis==6.170.15
	touch $@

$(VENV45)/.installed: requirements-bpy45.txt
	@test -n "$(PYTHON311)" || { echo "error: Python 3.11 not found on PATH or through pyenv" >&2; exit 2; }
	test -x $(PY45) || $(PYTHON311) -m venv $(VENV45)
	$(PY45) -m pip install --quiet --upgrade pip
	$(PY45) -m pip install --quiet -r requirements-bpy45.txt
	touch $@

venv: $(VENV)/.installed
venv311: $(VENV311)/.installed
venv45: $(VENV45)/.installed

test: test-backend test-backend-311 test-addon test-blender45

test-backend: venv
	$(PY) -m pytest tests/precompute

test-backend-311: venv311
	$(PY311) -m pytest tests/precompute

test-addon: venv
	$(PY) -m pytest tests/addon

# Smoke run on Blender 4.5 LTS (Python 3.11): install the zip, bake, both node groups, one EEVEE render.
test-blender45: venv45
	$(PY45) -m pytest tests/blender45

demo: venv
	mkdir -p $(dir $(DEMO))
	$(PY) -m precompute bake $(PRESET) --out $(DEMO) --force --contact-sheet $(DEMO:.loom=-contact.png)
	$(PY) tools/render_preview.py $(DEMO) out/preview.png

bench: venv
	$(PY) -m precompute.bench heightfield
	$(PY) -m precompute.bench geometry
	$(PY) -m precompute.bench relax
	$(PY) -m precompute.bench mesh
	$(PY) -m precompute.bench shading --repeat 2
	$(PY) -m precompute.bench volume
	$(PY) -m precompute.bench slicing --repeat 2
	$(PY) -m precompute.bench fitting --repeat 1

docs: venv
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict
	@echo "site: build/site/index.html"

# The gallery's pictures (docs/images): every shipped preset's preview and the garment in EEVEE and Cycles;
# existing pictures are kept unless FORCE=1. Run by whoever builds a release, before `make docs`.
gallery: venv
	$(PY) tools/gallery_pictures.py $(if $(FORCE),--force)

extension: venv
	$(PY) tools/build_extension.py --output-dir dist

# The Blender asset library of cloth (docs/user-guide.md, "Cloth asset library"): every shipped preset baked
# by the batch into assets/bundles (2 local workers; --resume keeps what an earlier run baked), then
# assets/Loomlight Cloth.blend and its catalogs. Run before `make extension` to ship it; never at install time.
assets: venv
	$(PY) -m precompute assets presets/*.toml --out-dir assets --local 2 --resume

clean:
	rm -rf dist wheels out build .pytest_cache
