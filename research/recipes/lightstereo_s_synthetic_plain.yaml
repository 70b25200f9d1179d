# LightStereo-S, fifth mixed stage: plain painted buildings in the driving frames, fine-tuned from the
# shipped `synthetic` weights (the result of lightstereo_s_synthetic_kitti.yaml).
#
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_plain.yaml --out runs/s_plain
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: on the driving_kitti set the shipped file's errors are not spread over the frame. Split
# by surface (non-occluded pixels, true disparity and its horizontal slope), a quarter of all its D1
# errors lie on gently slanted surfaces (0.01-0.05 px of disparity per pixel: facades running along the
# road, D1 22 %, EPE 5.0 against 6.2 % on the road), and the errors at 10-20 px are overestimates (median
# +3.5 to +19 px per frame). The two frames with most of them show why: a large flat orange wall and a
# facade washed out by glare, both answered far too near. The generator paints every building with a
# generic texture (photographs, noise, stripes), so plain walls that only their edges and the road can
# place are rare. This stage adds them (`weak_facades`: a building painted one colour with faint noise,
# its windows kept half the time). Each batch position draws
#   A (0.30) the first stage's mix at 288 x 512, max_disp 128 (default 0.25, driving 0.15, room 0.6),
#   K (0.40) whole 375 x 1242 driving frames with the bottom row at 50-110 px, 40 % of buildings plain,
#   B (0.10) whole 375 x 1242 driving frames of the wide rig (150-200 px), 40 % of buildings plain,
#   C (0.20) dense clutter: the default family with 40-90 objects at 352 x 640, disparities to 191 px.
# New seeds throughout (60-63), crops 288 x 576, batch 4, the fourth stage's peak learning rate.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps, exported as 2;
#   sets        those of lightstereo_s_synthetic_kitti.yaml, unchanged (none has plain buildings added):
#               (c) room bad-2 (scale 1), (d) Motorcycle bad-2 (`--scale auto`), (e) driving_full D1
#               (scale 1), (f) clutter bad-3 (scale 1, its EPE reported), (g) driving_kitti D1 (scale 1).
#               (a) default and (b) 448-wide driving reported, not scored. Candidate 1's figures are
#               those measured for it as stage 25's candidate 2 (shipped): 17.78, 10.94, 18.35, 45.35,
#               12.56; mean 20.997.
#   score       the mean of (c), (d), (e), (f) and (g); lowest wins. A candidate whose Motorcycle figure
#               is above 14.0 % is out unless all are. The Cones pair is used for no choice: measured after
#               it, for reporting.
#               (research/scripts/score_synthetic_families.py --sets room,motorcycle,driving_full,clutter,driving_kitti)
#   half-way    candidate 4 is scored on (g) and (e) when it is written. If neither improves on
#               candidate 1 by at least 1.0 point, the run stops there: the data, not the length, is
#               what to change next.
#               (Written when it did: candidate 4, step 200, scored (g) 14.002 and (e) 17.849 against
#               12.563 and 18.348: (g) got worse, (e) moved by 0.5, so the run was stopped (SIGTERM,
#               step 210: candidate 2). Scores: 1 20.997, 2 21.907, 3 21.185, 4 21.962; candidate 1,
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
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 60, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6}}
    - name: synthetic
      weight: 0.40
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 61, layout: driving,
                road_disp: [50, 110], weak_facades: 0.4}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 62, layout: driving,
                weak_facades: 0.4}
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 63, num_objects: [40, 90],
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
  steps: 400  # 7-12 s per step on the 2-core CPU box: rendering the full-scale frames takes a core
  max_minutes: 72
  lr: 3.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 60
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
