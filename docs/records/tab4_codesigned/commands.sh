# Tab. IV's co-designed robots. The long jump: the best design of the long-jump `ours` record (Tab. III, 200-iteration
# fine-tune from every level, trial 5), fine-tuned again with the record's settings and seed (one H200, commit de6b457;
# the record keeps no checkpoints). The high jump: the best trial's own fine-tuned checkpoint (trial 15 of the
# high-jump `ours` record). Both ladders, and the generalist's on the same ξ, on a 2-core CPU, about 75 s each.
python -m parkour.finetune checkpoint=checkpoints/generalist/model.pt task=long_jump \
    "morphology.xi=[1.398327255057,0.834207815179,1.4,0.734680840365]" runner.max_iterations=200 \
    env.curriculum.max_init_level=9 runner.save_interval=0 device=cuda:0 seed=1 torch_threads=4 hydra.run.dir=runs/tab4/lj_best_ft
XL="1.398327255057 0.834207815179 1.4 0.734680840365"; XH="1.233539769687 1.4 1.1928506811 1.4"
python -m codesign.experiments.jump_ladder --checkpoint runs/tab4/lj_best_ft/model_199.pt --attempts 256 --task long_jump \
    --xi $XL --out-dir ladder_lj_ft torch_threads=2
python -m codesign.experiments.jump_ladder --checkpoint runs/codesign/high_jump-ours200all/trials/0015/finetune/model_199.pt \
    --attempts 256 --task high_jump --xi $XH --out-dir ladder_hj_ft torch_threads=2
python -m codesign.experiments.jump_ladder --checkpoint checkpoints/generalist/model.pt --attempts 256 --task long_jump \
    --xi $XL --out-dir ladder_lj_gen torch_threads=2
python -m codesign.experiments.jump_ladder --checkpoint checkpoints/generalist/model.pt --attempts 256 --task high_jump \
    --xi $XH --out-dir ladder_hj_gen torch_threads=2
# The rollout strip (docs/figures/codesigned_long_jump_strip.png: the fine-tuned policy above, the generalist below,
# the same legs, on the course's top level: every gap 1.4 m over a 1 m deep pit); frames.json of each here.
P="task=long_jump evaluate.course=true play.level=9 play.seconds=14 play.fps=10 play.width=320 play.height=180 \
   play.snapshot_every_s=1.0 play.snapshot_columns=5 play.web=false task.terrain.params.gap.depth=[1.0,1.0]"
python -m parkour.play checkpoint=runs/tab4/lj_best_ft/model_199.pt "play.xi=[[$(echo $XL | tr ' ' ,)]]" $P \
    "play.label='co-designed legs: fine-tuned policy'" hydra.run.dir=runs/tab4/play_ft
python -m parkour.play checkpoint=checkpoints/generalist/model.pt "play.xi=[[$(echo $XL | tr ' ' ,)]]" $P play.colour_offset=1 \
    "play.label='co-designed legs: generalist as is'" hydra.run.dir=runs/tab4/play_gen
