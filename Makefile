# flexlink: every target sets the workspace up first (idempotent, ~1 s when nothing changed).
SHELL := /bin/bash
.SHELLFLAGS := -e -o pipefail -c
ENV := source scripts/env.sh
PYTEST_ARGS ?=
RUNS_DIR ?= runs
UPGRADE ?=

.PHONY: all setup lock run test bench lint docs-tables clean

all: test

setup:
	@bash scripts/bootstrap.sh

## Re-resolve requirements/lock.txt (what the bootstrap installs) from requirements/ros.txt and
## requirements/python.txt: run it after changing those, commit the lock. Keeps every pin that
## still fits; UPGRADE=1 moves everything to the newest allowed, UPGRADE="numpy scipy" just those.
## Needs PyPI, not the venv (works when the lock is out of date).
lock:
	@UPGRADE="$(UPGRADE)" bash scripts/lock.sh

## The main job: a 2 s closed-loop step to theta_d = 0.5 rad on the rig preset quanser_stage2 with its GA gains (config/gains/quanser_stage2_ga.yaml), through the
## 1 kHz node graph (lockstep), recorded to a bag; prints the step metrics and where the bag and
## plots went.
run: setup
	@$(ENV) && flexlink up --mode lockstep --duration 2 --setpoint 0.5 \
	  --gains config/gains/quanser_stage2_ga.yaml --runs-dir $(RUNS_DIR) --report

test: setup
	@$(ENV) && python -m pytest $(PYTEST_ARGS)

bench: setup
	@$(ENV) && for b in bench/*.py; do echo "== $$b"; python "$$b"; done

## Regenerate the stability tables of docs/model.md and docs/control.md with flexlink analyze
## (scripts/stability_tables.py; a few minutes).
docs-tables: setup
	@$(ENV) && python scripts/stability_tables.py

lint: setup
	@$(ENV) && ruff check . && ruff format --check . && mypy

clean:
	rm -rf build install log .venv .pytest_cache .mypy_cache .ruff_cache
