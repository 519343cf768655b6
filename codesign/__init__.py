"""Morphology co-design (paper Sec. II-D): BoTorch BO over leg scales ξ with a fine-tune embedded per candidate.

space.py     ξ ∈ bounds⁴ <-> unit cube, bound checks          bo.py       Sobol design, SingleTaskGP, qLogNEI
record.py    trials.jsonl: append-only, fsync'd, resumable   loop.py     the loop (fitness injected, failures kept)
fitness.py   fine-tune + evaluate via parkour.api, in-process or in a child (candidate.py)
run.py       python -m codesign.run (Hydra)                  report.py   python -m codesign.report RUN_DIR
heatmap.py   python -m codesign.heatmap (paper Fig. 6)        demo.py     make demo
"""
