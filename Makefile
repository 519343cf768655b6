# Two commands on a fresh machine: `make demo` (a tiny end-to-end co-design on CPU) and `make test`.
PY      ?= python3
VENV    ?= .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
ARGS    ?=
TORCH   ?= torch==2.13.0
# PyTorch's index of CPU-only wheels, where `make install` takes torch from. TORCH_INDEX= (empty): pip's own indexes,
# where PyPI's torch for Linux is the CUDA build (several GB).
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
NGPUS   ?= 2

.PHONY: install test-deps test test-fast demo play diagnose pretrain pretrain-multigpu finetune evaluate codesign pipeline heatmap offline report bench stand clean

install: $(STAMP)

# torch first, the CPU build from TORCH_INDEX (a plain `torch` from PyPI is a multi-GB CUDA build); where that index
# does not answer, from pip's own indexes (PyPI: the CUDA build); the line after it says which build it is. Then the
# package, editable (a torch already in the venv that satisfies TORCH stays as it is: a CUDA build installed first).
$(STAMP): pyproject.toml
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q "$(TORCH)" $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX) --timeout 20 --retries 1) || \
	  { echo "note: no $(TORCH) from $(TORCH_INDEX): torch from pip's own indexes"; $(VPY) -m pip install -q "$(TORCH)"; }
	@$(VPY) -c "import torch; c = torch.version.cuda; \
	  print(f'installed torch {torch.__version__}:', f'the CUDA {c} build' if c else 'the CPU build (no CUDA)')"
	$(VPY) -m pip install -q -e ".[dev]"
	@# parkour.play renders offscreen through EGL (Mesa's software renderer on a machine without a GPU)
	@dpkg -s libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  apt-get install -y -q libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null; } || \
	  echo "note: install libegl1 libegl-mesa0 libgl1-mesa-dri for parkour.play (offscreen rendering)"
	touch $(STAMP)

# What only the tests need: tests/test_web_recording.py opens parkour.play's 3D web recording in headless Chromium
# (software WebGL); installed as root with apt-get where it is missing.
test-deps:
	@dpkg -s chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { apt-get install -y -q chromium >/dev/null || { apt-get update -q >/dev/null && \
	    apt-get install -y -q chromium >/dev/null; }; }; } || \
	  echo "note: install chromium for tests/test_web_recording.py (the web recording in a headless browser)"

test: install test-deps
	$(VPY) -m pytest -q $(ARGS)

test-fast: install test-deps
	$(VPY) -m pytest -q -m "not slow" $(ARGS)

demo: install
	$(VPY) -m codesign.demo $(ARGS)

pretrain: install
	$(VPY) -m parkour.pretrain $(ARGS)

# Multi-GPU pre-training, one process per GPU (docs/scaling.md); env.num_envs is per GPU.
pretrain-multigpu: install
	$(VENV)/bin/torchrun --standalone --nproc_per_node=$(NGPUS) -m parkour.pretrain device=cuda $(ARGS)

finetune: install
	$(VPY) -m parkour.finetune $(ARGS)

evaluate: install
	$(VPY) -m parkour.evaluate $(ARGS)

# Watch a policy: video, GIF and snapshot strip of a few robots side by side (conf/play.yaml).
play: install
	$(VPY) -m parkour.play $(ARGS)

# What a checkpoint does per tile type (conf/diagnose.yaml): make diagnose ARGS="checkpoints/generalist/model.pt"
diagnose: install
	$(VPY) -m parkour.diagnose $(ARGS)

codesign: install
	$(VPY) -m codesign.run $(ARGS)

# Pre-training, then co-design from its last checkpoint (codesign/pipeline.py):
# make pipeline ARGS='--out runs/pipeline --pretrain "device=cuda:0" --codesign "task=long_jump device=cuda:0"'
pipeline: install
	$(VPY) -m codesign.pipeline $(ARGS)

heatmap: install
	$(VPY) -m codesign.heatmap $(ARGS)

# The offline co-design baselines' policy (Offline-PCODP: offline.method=offline_pcodp; EAT: offline.method=eat).
offline: install
	$(VPY) -m codesign.offline $(ARGS)

report: install
	$(VPY) -m codesign.report $(ARGS)

bench: install
	$(VPY) -m parkour.bench $(ARGS)

stand: install
	$(VPY) -m envs.stand $(ARGS)

clean:
	rm -rf $(VENV) outputs .pytest_cache
