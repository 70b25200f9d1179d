# LightStereo-S, third mixed stage: more of the disparity range above 128 px, and more rooms,
# fine-tuned from the shipped `synthetic` weights (the result of lightstereo_s_synthetic_fullscale.yaml).
#
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_highdisp.yaml --out runs/s_highdisp
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: the second stage moved full-scale driving (D1 36.8 -> 19.9 %) but not the clutter
# set's bad-3 (46.5 -> 46.3 %), and rooms went back (bad-2 17.1 -> 19.0 %). On the clutter set
# (non-occluded pixels, shipped file, scale 1) the error sits in the range the first stage never saw:
# EPE 2.6-2.8 px for ground truth 64-128 px, 12.3 px for 128-160 px, 18.7 px for 160-192 px (20 % of
# the pixels), and at depth edges (13.1 px within 4 px of one, 4.8 px away from them). So this stage
# draws more scenes that hold large disparities on surfaces big enough to learn the range from, and
# gives rooms a larger share. Each batch position draws
#   A (0.30) the first stage's mix at 288 x 512, max_disp 128 (default 0.25, driving 0.15, room 0.6),
#   B (0.35) whole 375 x 1242 driving frames (bottom row at 150-200 px, clamped to 191), cropped,
#   C (0.20) dense clutter: the default family with 40-90 objects at 352 x 640, disparities to 191 px,
#            a far background in one scene of five (the second stage's C),
#   D (0.15) open clutter: the default family with 15-45 objects at 320 x 640, disparities to 191 px,
#            a far background in one scene of five: fewer, larger surfaces across the whole range.
# Crops 288 x 576, batch 4, fp32 on this CPU, 2 threads + 1 rendering worker; a lower peak than the
# second stage's (3e-4 against 4e-4).
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps, exported as 2;
#   sets        those of lightstereo_s_synthetic_fullscale.yaml, unchanged: (c) room bad-2 (scale 1),
#               (d) Motorcycle bad-2 (`--scale auto`), (e) driving_full D1 (scale 1), (f) clutter bad-3
#               (scale 1, its EPE reported); (a) default and (b) 448-wide driving reported, not scored.
#               Candidate 1's figures are those measured for it when it was chosen (same file, same
#               deterministic evaluation): 18.959, 11.190, 19.882, 46.326.
#   score       the mean of (c), (d), (e) and (f); lowest wins. A candidate whose Motorcycle figure is
#               above 14.0 % is out unless all are. The Cones pair is used for no choice: measured after
#               it, for reporting.  (research/scripts/score_synthetic_families.py --sets room,motorcycle,driving_full,clutter)
#   half-way    candidate 4 is scored on (e) and (f) when it is written. If neither improves on
#               candidate 1 by at least 1.0 point, the run stops there: the data, not the length, is
#               what to change next.
#               (Written when it did, after candidate 4's figures on (e) and (f), 19.203 and 45.655
#               against 19.882 and 46.326, and before any other: the run was stopped at step 321;
#               candidate 2 is that step's checkpoint, and the four candidates are scored as above.)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.30
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 40, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6}}
    - name: synthetic
      weight: 0.35
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 41, layout: driving}
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 42, num_objects: [40, 90],
                far_background: 0.2}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 320, width: 640, max_disp: 192, seed: 43, num_objects: [15, 45],
                far_background: 0.2}
  epoch_size: 20000
  val: null
  num_workers: 1
  augment:
    crop: [288, 576]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 3.0, shot: 0.05, noise_prob: 0.8,
             jpeg_quality: [60, 95], jpeg_prob: 0.2}
    scale: false
    vertical_jitter: false
train:
  batch_size: 4
  steps: 600  # 7-12 s per step on the 2-core CPU box: rendering the full-scale frames takes a core
  max_minutes: 80
  lr: 3.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 40
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
