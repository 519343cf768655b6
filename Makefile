# Two commands on a fresh machine: `make demo` (a tiny end-to-end co-design on CPU) and `make test`.
PY      ?= python3
VENV    ?= .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
ARGS    ?=
TORCH   ?= torch==2.13.0
NGPUS   ?= 2

.PHONY: install test test-fast demo play diagnose pretrain pretrain-multigpu finetune evaluate codesign heatmap offline report bench stand clean

install: $(STAMP)

# The CPU build of torch first (a plain `torch` would pull a multi-GB CUDA build); then the package, editable.
$(STAMP): pyproject.toml
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q "$(TORCH)"
	$(VPY) -m pip install -q -e ".[dev]"
	@# parkour.play renders offscreen through EGL (Mesa's software renderer on a machine without a GPU)
	@dpkg -s libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  apt-get install -y -q libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null; } || \
	  echo "note: install libegl1 libegl-mesa0 libgl1-mesa-dri for parkour.play (offscreen rendering)"
	@# tests/test_web_recording.py opens parkour.play's 3D web recording in headless Chromium (software WebGL)
	@dpkg -s chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { apt-get install -y -q chromium >/dev/null || { apt-get update -q >/dev/null && \
	    apt-get install -y -q chromium >/dev/null; }; }; } || \
	  echo "note: install chromium for tests/test_web_recording.py (the web recording in a headless browser)"
	touch $(STAMP)

test: install
	$(VPY) -m pytest -q $(ARGS)

test-fast: install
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
