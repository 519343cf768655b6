# python -m parkour.play checkpoint=PATH [task=long_jump] ["play.xi=[[1,1,1,1],[0.8,0.8,1.3,1.3]]"]: a few robots
# run deterministically side by side on one tile; writes play.mp4, play.gif, a strip of snapshots (paper Fig. 7)
# and frames.json to the run dir. Rendered offscreen by MuJoCo (EGL; MUJOCO_GL=osmesa for OSMesa), no display.
# play.web: also web/, a 3D recording to scrub and orbit in a browser (envs/web_recording.py); play.serve=true then
# serves it over HTTP until Ctrl-C.
defaults:
  - evaluate
  - _self_

job: play
evaluate:
  course: false               # the training tiles of the task; true: its fitness course (parkour/course.py)
env:
  num_envs: 1                 # set to the number of robots (play.xi)
  curriculum:
    enabled: false            # the robots stay on the tile they start on
play:
  xi: null                    # robots side by side, one ξ each ([[...], [...]]); null: morphology.xi or nominal
  tile_type: null             # gap | platform | hurdle | step | flat; null: the task's first column
  level: 4                    # terrain level (difficulty) of that tile
  seconds: 8.0                # simulated time recorded
  fps: 25
  width: 640
  height: 360
  spacing: 1.0                # m between neighbouring robots in the picture
  camera: {distance: 3.0, azimuth: 75.0, elevation: -12.0, smooth: 0.9}   # from the side, a little behind
  snapshot_every_s: 0.5       # the strip: one picture per this many seconds
  snapshot_columns: 8
  gif_width: 320              # the GIF is scaled to this width, every second frame (small, for docs)
  colour_offset: 0            # robot k is drawn in palette colour k + this (recordings put side by side differ)
  label: null                 # text written on every picture (e.g. which robot and policy it is)
  web: true                   # also the 3D web recording: web_dir/index.html (viser's client) + web_recording
  web_dir: web                # in the run dir
  web_recording: recording.viser
  web_fps: 25                 # states recorded per simulated second
  serve: false                # true: after writing, serve web_dir over HTTP and print its address (Ctrl-C stops)
  serve_host: 127.0.0.1
  serve_port: 8000            # 0: any free port
hydra:
  run:
    dir: runs/play/${now:%Y-%m-%d_%H-%M-%S}
