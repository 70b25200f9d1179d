# LightStereo-S, fourth mixed stage: driving frames with KITTI's own geometry, fine-tuned from the
# shipped `synthetic` weights (the result of lightstereo_s_synthetic_highdisp.yaml).
#
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_kitti.yaml --out runs/s_kitti
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: the full-scale driving frames of the second and third stages put the road's bottom row
# at 150-200 px on a 1242-wide frame, a rig with 2.3-3.1x KITTI's baseline. KITTI's calibration
# (f 721 px, B 0.54 m, cameras 1.65 m above the road, horizon near row 173 of 375) puts it near 65 px,
# and every other disparity of the frame scales with it: a car 10 m ahead is at 39 px, not 90-120. On
# driving frames with that geometry (the new `driving_kitti` set) the shipped file has D1 14.8 %
# (SGBM 36.1 %), with a third of its errors on non-occluded pixels at 10-20 px (facades and street
# furniture at 20-40 m, EPE 8.6 px there) and 61 % in the upper 150 rows. So this stage trains on
# that geometry, and keeps a smaller share of the wide rig. Each batch position draws
#   A (0.30) the first stage's mix at 288 x 512, max_disp 128 (default 0.25, driving 0.15, room 0.6),
#   K (0.35) whole 375 x 1242 driving frames with the bottom row at 50-110 px (KITTI's geometry and
#            somewhat wider rigs), cropped,
#   B (0.15) whole 375 x 1242 driving frames with the bottom row at 150-200 px (the wide rig), cropped,
#   C (0.20) dense clutter: the default family with 40-90 objects at 352 x 640, disparities to 191 px,
#            a far background in one scene of five.
# Crops 288 x 576, batch 4, fp32 on this CPU, 2 threads + 1 rendering worker, the third stage's peak.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps, exported as 2;
#   sets        those of lightstereo_s_synthetic_highdisp.yaml, unchanged: (c) room bad-2 (scale 1),
#               (d) Motorcycle bad-2 (`--scale auto`), (e) driving_full D1 (scale 1), (f) clutter bad-3
#               (scale 1, its EPE reported); and (g) driving_kitti: the driving family at 375 x 1242,
#               road_disp [55, 80], max_disp 192, seed 2800025, 6 pairs, `--protocol kitti2015`, D1-all %
#               pooled, all px, `--scale 1`. (a) default and (b) 448-wide driving reported, not scored.
#               Candidate 1's (g) was measured before this rule was written (14.808, above); its other
#               figures are measured again with the same command.
#   score       the mean of (c), (d), (e), (f) and (g); lowest wins. A candidate whose Motorcycle figure
#               is above 14.0 % is out unless all are. The Cones pair is used for no choice: measured after
#               it, for reporting.
#               (research/scripts/score_synthetic_families.py --sets room,motorcycle,driving_full,clutter,driving_kitti)
#   half-way    candidate 4 is scored on (g) and (e) when it is written. If neither improves on
#               candidate 1 by at least 1.0 point, the run stops there: the data, not the length, is
#               what to change next.
#               (Written when it did: candidate 4, step 250, scored (g) 12.997 and (e) 18.327 against
#               14.808 and 18.520; (g) moved by 1.8 points, so the run went on. It then ran into
#               train.max_minutes at step 453 of 500, lr down to 8e-6: candidate 2 is that step.)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.30
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 50, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6}}
    - name: synthetic
      weight: 0.35
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 51, layout: driving,
                road_disp: [50, 110]}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 52, layout: driving}
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 53, num_objects: [40, 90],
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
  steps: 500  # 7-12 s per step on the 2-core CPU box: rendering the full-scale frames takes a core
  max_minutes: 85
  lr: 3.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 50
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
