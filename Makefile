VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-slow demo bench bench-results ablation study bench-gpu reproduce-dvs-gesture reproduce-nepic lint docs clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: install
	$(PY) -m pytest -q

test-slow: install
	$(PY) -m pytest -q -m slow

demo: install
	$(VENV)/bin/eventtransact fit --config configs/synthetic.yaml
	$(VENV)/bin/eventtransact test --config configs/synthetic.yaml \
		--ckpt_path "$$(cat runs/synthetic/LATEST)/checkpoints/best.ckpt"

bench: install
	$(PY) benchmarks/binning.py
	$(PY) benchmarks/dataloader.py
	$(PY) benchmarks/streaming.py
	$(PY) benchmarks/live_stream.py
	$(PY) benchmarks/latency.py --device cpu --compile
	$(PY) benchmarks/train_throughput.py --device cpu
	$(PY) benchmarks/optimizer_step.py
	$(PY) benchmarks/plot_accuracy_latency.py --latency benchmarks/results/latency-cpu.json
	$(PY) benchmarks/summarize.py

# bench-results: make demo's figures (a few minutes). ablation: the N-MNIST recipe (configs/nmnist.yaml as it is)
# on the held-out ids and on the development split (5 seeds each), two earlier development-split studies (run on
# the recipe of their day, which their results files name), the N-MNIST samples read from the folder beside the
# checkout (see the script), and the DVS128 leave-one-recording-out of the config and of Eq. 2 (5 seeds x 8 folds
# each) on the folder DVS128_ROOT of those 8 recordings (not shipped): 120 fits.
DVS128_ROOT ?= $(error set DVS128_ROOT=PATH, the folder of the 8 DVS128 recordings)
bench-results: install
	$(PY) benchmarks/demo.py
	$(PY) benchmarks/summarize.py

ablation: install
	$(PY) studies/nmnist_ablation.py --name nmnist_held_long_all --variants long_all --checkpoint last --seeds 0 1 2 3 4 --jobs 2
	$(PY) studies/nmnist_ablation.py --dev --name nmnist_dev_long_all --variants long_all --checkpoint last --seeds 0 1 2 3 4 --jobs 2
	$(PY) studies/nmnist_ablation.py --dev --seeds 0 1 2 --variants recipe affine ema combo epochs50 cnn_m
	$(PY) studies/nmnist_ablation.py --dev --name nmnist_lec_dev --seeds 0 1 2 --variants recipe lec_a0.03 lec_paper_small lec_a0.3
	$(PY) benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 1 2 3 4 --name dvs128_loro \
		-- --data.init_args.root=$(DVS128_ROOT) --data.init_args.class_from=filename '--data.init_args.classes=[walking,standing_up,clamp]'
	$(PY) benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 1 2 3 4 --name dvs128_lec \
		--variant 'paper=--model.alpha=1 --model.grad_norm_every=10' -- --data.init_args.root=$(DVS128_ROOT) --data.init_args.class_from=filename '--data.init_args.classes=[walking,standing_up,clamp]'
	$(PY) benchmarks/summarize.py

# study: rerun one study of studies/manifest.yaml (NAME=...; `python studies/run.py --list` names them; DVS128
# studies need DVS128_ROOT=PATH), then rewrite the results pages.
study: install
	@test -n "$(NAME)" || { echo "usage: make study NAME=<study> (python studies/run.py --list names them)"; exit 2; }
	$(PY) studies/run.py "$(NAME)"
	$(PY) benchmarks/summarize.py

bench-gpu: install
	bash benchmarks/gpu.sh

# The paper's protocols (fit + test with the configs' settings; a GPU job): ROOT is the data set's folder,
# ARGS go to fit and test, e.g. ARGS=--trainer.precision=bf16-mixed. Results: benchmarks/results/reproduce-*.
reproduce-dvs-gesture: install
	@test -n "$(ROOT)" || { echo "usage: make reproduce-dvs-gesture ROOT=PATH (eventtransact download dvs-gesture --root PATH fetches it)"; exit 2; }
	$(PY) benchmarks/reproduce.py dvs-gesture --root "$(ROOT)" -- $(ARGS)

reproduce-nepic: install
	@test -n "$(ROOT)" || { echo "usage: make reproduce-nepic ROOT=PATH (voxels_xy_3/ and the MM-SADA split pickles)"; exit 2; }
	$(PY) benchmarks/reproduce.py nepic --root "$(ROOT)" -- $(ARGS)

lint: install
	$(VENV)/bin/ruff check src tests benchmarks

# the documentation site (MkDocs), built into site/; `$(VENV)/bin/mkdocs serve` serves it while you edit
docs: install
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
