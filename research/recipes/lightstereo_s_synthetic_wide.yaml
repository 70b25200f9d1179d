# LightStereo-S, sixth mixed stage: KITTI-wide crops (320 x 1024, as issue 28 asks), fine-tuned from the
# shipped `synthetic` weights (the result of lightstereo_s_synthetic_kitti.yaml).
#
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_wide.yaml --out runs/s_wide
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: where the shipped file still fails on KITTI-geometry frames is on surfaces that only
# their surroundings can place: facades slanted along the road (EPE 5.7 px against 1.2 px on
# fronto-parallel surfaces) and large plain walls, answered far too near. Every earlier stage trained
# on 288 x 576 crops: a quarter of a 375 x 1242 frame's width, so most crops of a facade never show the
# road that meets it or the far end it runs to, and a plain wall often fills the crop. Painting walls
# plain (stage 26) did not help. This stage keeps stage 25's scenes (new seeds) and changes what one
# sample shows: crops of 320 x 1024, five sixths of the frame's width, at batch 2 (the same pixels per
# step as 4 x 288 x 576). The first-stage mix and the clutter are rendered at 1024 wide for it. Each
# batch position draws
#   A (0.30) the first stage's mix at 320 x 1024, max_disp 128 (default 0.25, driving 0.15, room 0.6),
#   K (0.35) whole 375 x 1242 driving frames with the bottom row at 50-110 px (KITTI's geometry),
#   B (0.15) whole 375 x 1242 driving frames of the wide rig (150-200 px),
#   C (0.20) dense clutter: the default family with 40-90 objects at 352 x 1024, disparities to 191 px.
# Peak learning rate 2e-4 (3e-4 at batch 4 before; restarting at 3e-4 cost about half a point by mid-run
# in stage 26's control).
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps, exported as 2;
#   sets        those of lightstereo_s_synthetic_kitti.yaml, unchanged: (c) room bad-2 (scale 1),
#               (d) Motorcycle bad-2 (`--scale auto`), (e) driving_full D1 (scale 1), (f) clutter bad-3
#               (scale 1, its EPE reported), (g) driving_kitti D1 (scale 1). (a) default and (b) 448-wide
#               driving reported, not scored. Candidate 1's figures are those measured for it as stage
#               25's candidate 2 (shipped): 17.78, 10.94, 18.35, 45.35, 12.56; mean 20.997.
#   score       the mean of (c), (d), (e), (f) and (g); lowest wins. A candidate whose Motorcycle figure
#               is above 14.0 % is out unless all are. The Cones pair is used for no choice: measured after
#               it, for reporting.
#               (research/scripts/score_synthetic_families.py --sets room,motorcycle,driving_full,clutter,driving_kitti)
#   half-way    candidate 4 is scored on (g) and (e) when it is written. If neither improves on
#               candidate 1 by at least 1.0 point, the run stops there: the data, not the length, is
#               what to change next.
#               (Written when it did: candidate 4, step 300, scored (g) 13.417 and (e) 18.170 against
#               12.563 and 18.348: (g) got worse, (e) moved by 0.2, so the run was stopped (SIGTERM,
#               step 324: candidate 2). Scores: 1 20.997, 2 22.232, 3 21.341, 4 22.013; candidate 1,
#               the file as it was, stays shipped.)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.30
      options: {num_samples: 200000, height: 320, width: 1024, max_disp: 128, seed: 70, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6}}
    - name: synthetic
      weight: 0.35
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 71, layout: driving,
                road_disp: [50, 110]}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 72, layout: driving}
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 352, width: 1024, max_disp: 192, seed: 73, num_objects: [40, 90],
                far_background: 0.2}
  epoch_size: 20000
  val: null
  num_workers: 1
  augment:
    crop: [320, 1024]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 3.0, shot: 0.05, noise_prob: 0.8,
             jpeg_quality: [60, 95], jpeg_prob: 0.2}
    scale: false
    vertical_jitter: false
train:
  batch_size: 2
  steps: 600  # about 8 s per step on the 2-core CPU box: rendering the 1024-wide frames takes a core
  max_minutes: 85
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 70
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
