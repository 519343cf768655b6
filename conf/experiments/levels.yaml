# python -m codesign.experiments.levels: pre-training recipes (e.g. Fig. 4's regularization arms) compared on what
# their robots learnt at matched iterations, the seeds of a recipe pooled (mean ± standard error).
types: [gap, platform, hurdle, step]   # progress.jsonl episode/level/<type>; the score is their mean level minus
                                       # parked_weight (conf/experiments/ablate.yaml) x the parked fraction
window: 20                    # iterations averaged, the last ones up to each mark
at: [200, 400, 600, 800]      # the marks: iterations done
