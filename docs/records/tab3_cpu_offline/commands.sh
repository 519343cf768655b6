set -x
cd /work/main
P=.venv/bin/python
C="task=long_jump offline.expert_iterations=0 env.num_envs=64 offline.collect_steps=500 offline.train_steps=5000 torch_threads=2"
time $P -m codesign.offline offline.method=offline_pcodp offline.td3bc.batch_size=256 $C out_dir=/tmp/off/td3bc
time $P -m codesign.offline offline.method=eat offline.dt.batch_size=64 $C out_dir=/tmp/off/eat
R="task=long_jump codesign.n_trials=5 codesign.n_init=5 torch_threads=2"
time $P -m codesign.run codesign.method=offline_pcodp checkpoint=/tmp/off/td3bc/model.pt $R run_dir=/tmp/off/lj_offline_pcodp
time $P -m codesign.run codesign.method=eat checkpoint=/tmp/off/eat/model.pt $R run_dir=/tmp/off/lj_eat
time $P -m codesign.run codesign.method=online_pcodp $R run_dir=/tmp/off/lj_online_pcodp
echo CHAIN_DONE
