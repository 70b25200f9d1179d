# LightStereo-S fine-tuned from the shipped `synthetic` weights on a mix of the synthetic scene families:
# the default layered scenes (40 %), driving streets (35 %) and rooms (25 %), a pure function of
# (seed, index) per sample (see lightstereo.data.SyntheticStereo's `layout`).
#
#   lightstereo train --config recipes/lightstereo_s_synthetic_mixed.yaml --out runs/s_synth_mixed
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Sized for the 2-core CPU box: renders at 288 x 512 (driving disparities scaled from a 1242-wide frame,
# so the road's bottom row is at 62-82 px), crops 256 x 448, batch 4, 2 threads + 1 rendering worker.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50;
#   sets        (a) default family: `lightstereo eval --dataset synthetic --max-samples 8 --data-option
#                   seed=1000003` at 256 x 448, max_disp 128 (the usual set's first 8 pairs), bad-2 %, all px;
#               (b) driving family: seed 2800001, 8 pairs, layout driving, same size, with
#                   `--protocol kitti2015`: D1-all % (error > 3 px and > 5 % of gt, pooled, all px);
#               (c) room family: seed 2800002, 8 pairs, layout room, same size: bad-2 %, all px;
#               (d) Motorcycle (scripts/motorcycle_pair.py, resolution Q), bad-2 % all px, at
#                   `--scale auto` (the default scale, where the issue states its target);
#               (a)-(c) at `--scale 1`. The Cones pair is used for no choice: measured after it, for reporting.
#   score       the mean of the four figures; lowest wins. A candidate whose Motorcycle figure is above
#               14.0 % is out unless all are. Seeds 1000003, 2800001, 2800002 are disjoint from training's 28.
#   (research/scripts/score_synthetic_families.py runs the four commands for one file and prints the score.)
#   Amended at 17:45, before any figure of new weights (the first run went faster than planned): a second
#   run B continues from the first's last step,
#     lightstereo train --config recipes/lightstereo_s_synthetic_mixed.yaml --out runs/s_synth_mixed_b
#       --set model.weights=runs/s_synth_mixed/checkpoints/last.ckpt --set data.train.options.seed=29
#       --set train.seed=29 --steps 200 --set train.max_minutes=38
#   and the candidates are 1, 2 and 3 as above (2 and 3 from the first run), 4 = B's last step and
#   5 = the mean of 1 and B's last step (both exported as 2 and 3). Only candidates scored on all four
#   sets by 19:00 compete; the order of scoring is 2, 3, 4, 5.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    name: synthetic
    options:
      num_samples: 200000
      height: 288
      width: 512
      max_disp: 128
      seed: 28
      num_objects: [10, 45]
      far_background: 0.5
      layout: {default: 0.4, driving: 0.35, room: 0.25}
  val:
    name: synthetic
    options: {num_samples: 6, height: 256, width: 448, max_disp: 128, seed: 2800009,
              layout: {default: 0.4, driving: 0.35, room: 0.25}}
    max_samples: 6
  num_workers: 1
  augment:
    crop: [256, 448]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 3.0, shot: 0.05, noise_prob: 0.8,
             jpeg_quality: [60, 95], jpeg_prob: 0.2}
    scale: false
    vertical_jitter: false
train:
  batch_size: 4
  steps: 160  # what the shared 2-core box trains in about 70 minutes (about 30 s per step)
  lr: 4.0e-4  # warm start: the peak of the last stages
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 28
  device: cpu
  threads: 2
  log_every: 10
  val_every: 200
  ckpt_every: 50
  keep_checkpoints: 3
