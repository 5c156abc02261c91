# dvi: the whole study as a DAG. Every target is named after the file it makes, so an
# edit re-runs only what depends on it. `make all` = quick preset (2-core laptop,
# <= 15 min); `make paper` = the paper's scale (200k samples, every method).

PYTHON ?= python3
VENV   := .venv
DVI    := $(VENV)/bin/dvi
PY     := $(VENV)/bin/python
export DVI_NO_PROGRESS ?= 0

# ---- quick preset (override on the command line, e.g. make all SAMPLES=50000)
SAMPLES  ?= 20000
EPOCHS   ?= 30
TASKS    ?= 80
METHODS  ?= dvae,vae,ambient,dvae-3,rrt,rrtstar,rrtconnect,bitstar,dvae+ols,dvae+poly,dvae+bspline,dvae+oracle
WORKERS  ?= 2
# where collect's chunks and evaluate's episodes run: local (process pool) or ray (a local Ray instance of
# WORKERS CPUs, or the cluster at RAY_ADDRESS); the results do not depend on it
EXECUTOR ?= local
# an interrupted evaluation keeps its finished episodes in <out>.partial; the next make runs only the rest
# (RESUME= refuses a leftover partial run instead)
RESUME   ?= --resume
OMPL_BUDGET ?=  # s per OMPL call; empty = each planner's tuned budget (benchmarks/tune.py)
GRAPH_BUDGET ?= 0  # s per graph planning call, 0 = none (0.5 s starved 200k-node static searches)
SEED     ?= 11
EVAL_SEED ?= 4242  # never used while developing: the evaluation tasks are unseen
# Blocking tasks: the first obstacle crosses the straight motion when the arm would pass there
# (dev seeds 5 and 6 were used while developing; 4343 is unseen).
BLOCK_TASKS ?= 100  # 50 static + 50 throws: one throw is 2 points of the flying figure
BLOCK_SEED ?= 4343
BLOCK_METHODS ?= dvae,ambient,rrtconnect,rrtconnect-st,dvae+oracle

D ?= data
A ?= artifacts
EXTRA_GRAPHS ?= $(A)/graph-vae.h5 $(A)/graph-ambient.h5 $(A)/graph-dvae-3.h5

.PHONY: all paper report test lint bench clean distclean venv
# keep every intermediate artifact (trained models are inputs that graphs record)
.SECONDARY:

all: $(A)/report/report.md $(A)/report-blocking/report.md $(A)/tracks.h5 $(A)/plan.h5

venv: $(VENV)/.ready
$(VENV)/.ready: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q torch==2.13.0
	$(VENV)/bin/pip install -q -e '.[test]'
	touch $@

$(D)/samples.h5: $(VENV)/.ready
	$(DVI) collect --samples $(SAMPLES) --seed $(SEED) --executor $(EXECUTOR) --out $@ --force

$(A)/dvae.h5: $(D)/samples.h5
	$(DVI) train --samples $< --out $@ --model dvae --latent-dim 2 --epochs $(EPOCHS) --seed $(SEED) --force

$(A)/vae.h5: $(D)/samples.h5
	$(DVI) train --samples $< --out $@ --model vae --latent-dim 2 --epochs $(EPOCHS) --seed $(SEED) --force

$(A)/embedding.h5: $(A)/dvae.h5 $(D)/samples.h5
	$(DVI) embed --model $< --samples $(D)/samples.h5 --out $@ --force

$(A)/embedding-vae.h5: $(A)/vae.h5 $(D)/samples.h5
	$(DVI) embed --model $< --samples $(D)/samples.h5 --out $@ --force

$(A)/graph.h5: $(A)/embedding.h5
	$(DVI) build-graph --embedding $< --out $@ --force

$(A)/graph-vae.h5: $(A)/embedding-vae.h5
	$(DVI) build-graph --embedding $< --out $@ --force

$(A)/graph-ambient.h5: $(A)/embedding.h5
	$(DVI) build-graph --embedding $< --space ambient --out $@ --force

$(D)/scenarios-eval.h5: $(VENV)/.ready
	$(DVI) scenarios --kind mixed --count $(TASKS) --seed $(EVAL_SEED) --out $@ --force

$(A)/tracks.h5: $(D)/scenarios-eval.h5
	$(DVI) track --scenarios $< --out $@ --force

$(A)/plan.h5: $(A)/graph.h5 $(D)/scenarios-eval.h5
	$(DVI) plan --graph $< --scenarios $(D)/scenarios-eval.h5 --out $@ --force

# dvae-<D>: the embedding-dimension ablation (make paper)
$(A)/dvae-%.h5: $(D)/samples.h5
	$(DVI) train --samples $< --out $@ --model dvae --latent-dim $* --epochs $(EPOCHS) --seed $(SEED) --force

$(A)/embedding-dvae-%.h5: $(A)/dvae-%.h5 $(D)/samples.h5
	$(DVI) embed --model $< --samples $(D)/samples.h5 --out $@ --force

$(A)/graph-dvae-%.h5: $(A)/embedding-dvae-%.h5
	$(DVI) build-graph --embedding $< --out $@ --force

# evaluate writes the evaluation and its report in one run
$(A)/evaluation.h5 $(A)/report/report.md &: $(A)/graph.h5 $(EXTRA_GRAPHS) $(D)/scenarios-eval.h5
	$(DVI) evaluate --graph $(A)/graph.h5 --graphs $(A) --scenarios $(D)/scenarios-eval.h5 --methods $(METHODS) \
		--workers $(WORKERS) $(if $(strip $(OMPL_BUDGET)),--ompl-budget $(OMPL_BUDGET)) --graph-budget $(GRAPH_BUDGET) --seed $(SEED) --out $(A)/evaluation.h5 \
		--report $(A)/report --executor $(EXECUTOR) $(RESUME) --force

$(D)/scenarios-blocking.h5: $(VENV)/.ready
	$(DVI) scenarios --kind mixed --count $(BLOCK_TASKS) --seed $(BLOCK_SEED) --blocking --side-throws 0.5 \
		--static-time-limit 3 --out $@ --force

# what is possible at all on the blocking tasks (true ball, unlimited planning time; a lower bound)
$(A)/ceiling-blocking.json: $(A)/graph.h5 $(D)/scenarios-blocking.h5
	$(PY) benchmarks/ceiling.py --scenarios $(D)/scenarios-blocking.h5 --graph $(A)/graph.h5 --out $@

# the blocking tasks, with the easy tasks' success beside them in the report
BLOCK_REPORT = --beside $(A)/evaluation.h5 --label blocking --beside-label easy --ceiling $(A)/ceiling-blocking.json
$(A)/evaluation-blocking.h5 $(A)/report-blocking/report.md &: $(A)/graph.h5 $(A)/graph-ambient.h5 $(D)/scenarios-blocking.h5 $(A)/evaluation.h5 $(A)/ceiling-blocking.json
	$(DVI) evaluate --graph $(A)/graph.h5 --graphs $(A) --scenarios $(D)/scenarios-blocking.h5 --methods $(BLOCK_METHODS) \
		--workers $(WORKERS) $(if $(strip $(OMPL_BUDGET)),--ompl-budget $(OMPL_BUDGET)) --graph-budget $(GRAPH_BUDGET) --seed $(SEED) \
		--out $(A)/evaluation-blocking.h5 --report $(A)/report-blocking $(BLOCK_REPORT) --executor $(EXECUTOR) $(RESUME) --force

# rebuild both reports from the evaluations already there (after a change to the report alone: no episode runs)
report: $(VENV)/.ready
	$(DVI) report --evaluation $(A)/evaluation.h5 --out $(A)/report --force
	$(DVI) report --evaluation $(A)/evaluation-blocking.h5 --out $(A)/report-blocking $(BLOCK_REPORT) --force

# ---- the paper's scale: 200k samples, every method and ablation, >= 200 tasks of each kind
paper:
	$(MAKE) all SAMPLES=200000 EPOCHS=60 TASKS=400 D=data/paper A=artifacts/paper \
		EXTRA_GRAPHS="artifacts/paper/graph-vae.h5 artifacts/paper/graph-ambient.h5 artifacts/paper/graph-dvae-1.h5 artifacts/paper/graph-dvae-3.h5 artifacts/paper/graph-dvae-4.h5" \
		METHODS=dvae,vae,ambient,dvae-1,dvae-3,dvae-4,rrt,rrtstar,rrtconnect,bitstar,dvae+ols,dvae+poly,dvae+bspline,dvae+oracle

test: lint
	$(PY) -m pytest

lint: $(VENV)/.ready
	$(VENV)/bin/ruff check dvi tests benchmarks
	$(VENV)/bin/ruff format --check dvi tests benchmarks

bench: $(VENV)/.ready
	$(PY) benchmarks/collect.py

clean:
	rm -rf $(D) $(A)

distclean: clean
	rm -rf $(VENV)
