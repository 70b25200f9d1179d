# LightStereo-S, second mixed stage: driving frames at full KITTI scale and dense clutter up to 192 px,
# fine-tuned from the shipped `synthetic` weights (the result of lightstereo_s_synthetic_mixed.yaml).
#
#   lightstereo train --config recipes/lightstereo_s_synthetic_fullscale.yaml --out runs/s_fullscale
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: the first stage rendered driving streets at 512 px wide, so the road's bottom row sat
# at 62-82 px; on a real 1242-wide KITTI frame at scale 1 (what `--scale auto` picks there) it is at
# 150-200 px, a range the network had not been trained on in any street. And SceneFlow frames at scale 1
# hold dense clutter at up to 192 px, where the first stage stopped at 128. Each batch position draws
#   A (0.40) the first stage's mix at 288 x 512, max_disp 128 (default 0.3, driving 0.3, room 0.4),
#   B (0.35) whole 375 x 1242 driving frames (bottom row at 150-200 px, clamped to 191), cropped,
#   C (0.25) dense clutter: the default family with 40-90 objects at 352 x 640, disparities to 191 px,
#            a far background in one scene of five.
# Crops 288 x 576 (in B a window of a full-scale frame, as KITTI training crops are), batch 4, fp32 on
# this CPU, 2 threads + 1 rendering worker.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights; the shipped file's
# figures on the new sets (e) and (f) were not seen either):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps, exported as 2;
#   sets        (c) room family, (d) Motorcycle at `--scale auto`: as in lightstereo_s_synthetic_mixed.yaml;
#               (e) driving_full: the driving family at 375 x 1242, max_disp 192, seed 2800021, 6 pairs,
#                   `--protocol kitti2015`, D1-all % pooled, all px, `--scale 1`;
#               (f) clutter: the default family at 352 x 640, max_disp 192, num_objects [40, 90],
#                   far_background 0.2, seed 2800022, 6 pairs, bad-3 % (all px, `--scale 1`); its EPE is
#                   reported (the issue's SceneFlow-type target is in EPE) but not scored.
#               (a) default and (b) 448-wide driving of the first stage are reported, not scored.
#   score       the mean of (c), (d), (e) and (f); lowest wins. A candidate whose Motorcycle figure is
#               above 14.0 % is out unless all are. Seeds 2800021/2800022 are disjoint from training's
#               30-32. The Cones pair is used for no choice: measured after it, for reporting.
#               (research/scripts/score_synthetic_families.py --sets room,motorcycle,driving_full,clutter)
#   half-way    candidate 4 is scored on (e) and (f) when it is written. If neither improves on
#               candidate 1 by at least 1.0 point, the run stops there: the data, not the length, is
#               what to change next.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.40
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 30, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.3, driving: 0.3, room: 0.4}}
    - name: synthetic
      weight: 0.35
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 31, layout: driving}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 32, num_objects: [40, 90],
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
  steps: 700  # about 80 minutes on the 2-core CPU box (about 6.5 s per step)
  max_minutes: 88
  lr: 4.0e-4  # warm start: the peak of the earlier stages
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 30
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
