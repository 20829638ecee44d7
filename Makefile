# fiton-usd — the README's commands. Every target runs the idempotent `setup` first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.fiton-installed

.PHONY: setup demo test bench eval lint clean

setup: $(STAMP)
	@sh tools/setup_llvm.sh

# Re-installs only when the project's metadata changes.
$(STAMP): pyproject.toml
	@sh tools/setup_venv.sh "$(PYTHON)" "$(VENV)"
	@touch $@

demo: setup
	$(BIN)/fiton models
	$(BIN)/fiton mesh --model open-body --out renders/demo/open-body.obj
	$(BIN)/fiton mesh --model open-body --phenotype gender=1,height=0.8,weight=0.6 --out renders/demo/open-body-tall-male.ply
	$(BIN)/fiton mesh --model open-head --expression jawOpen=0.5,mouthSmileLeft=0.6,mouthSmileRight=0.6 --out renders/demo/open-head-smile.obj

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/python tools/bench_models.py

eval: setup
	$(BIN)/python tools/eval_models.py
	$(BIN)/python -m pytest -q -m slow -p no:cacheprovider

lint: setup
	$(BIN)/ruff check fiton_usd tools tests

clean:
	rm -rf $(VENV) renders/demo .pytest_cache
