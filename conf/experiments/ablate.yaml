# python -m parkour.ablate: training recipes side by side, scored on what the robots learn, the best kept training.
score_types: [gap, platform, hurdle, step]   # score = mean curriculum level over these tile types ...
parked_weight: 5.0            # ... minus this x the fraction of parked robots (progress.jsonl episode/level/*, /parked)
window: 20                    # iterations averaged, the last ones up to the slowest run's latest
select_after_s: 480           # score this long after the start (or --select-at-iteration K)
poll_s: 5
