# python -m codesign.experiments.tab3 RUN_DIR ...: the paper's Tab. III (best ξ, best fitness, best-so-far curves,
# wall times) from co-design records, and the paired difference of two runs at the ξ both evaluated.
out_dir: runs/tab3            # table.md, best_so_far.png
xi_decimals: 6                # ξ of two records are the same design when equal after rounding to this many decimals
