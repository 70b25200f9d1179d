# LightStereo-S, eighth mixed stage: right views misaligned by up to 1.5 px, fine-tuned from the shipped
# `synthetic` weights (the result of lightstereo_s_synthetic_rooms.yaml).
#
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_vjitter.yaml --out runs/s_vjitter
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: every pair the weights have trained on is rectified exactly, and real rigs are not: a
# cheap stereo camera's rows are often off by a pixel or more, and `auto` upsamples a 640 x 480 frame
# up to 2x, which doubles the error the network sees. Seen before this rule was written, on
# exploration seeds (no validation set) with the shipped file: rooms at 640 x 480 at `auto`, bad-2 15.1 %
# aligned, 22.2 / 31.0 / 72.9 % with the right view 0.5 / 1 / 2 px lower; KITTI-geometry frames at
# scale 1, D1 5.4 % aligned, 6.9 / 17.4 / 50.7 %. Blotches that follow the image texture on plain
# walls are what such a pair gives. This stage keeps stage 29's scenes (new seeds) and moves each
# crop's right view vertically by up to 1.5 px in half the samples (`vertical_jitter`; the left view
# and its ground truth stay exact). 240 steps, peak learning rate 2e-4, crops 288 x 576, batch 4.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights and before any
# figure of the two misaligned sets):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps (step 120), exported as 2;
#   sets        stage 29's six (room_32, room_vga, motorcycle, driving_full, driving_kitti_24,
#               clutter_18, each at its scale) and the two misaligned sets (room_vga_dy1 at `auto`,
#               driving_kitti_24_dy1 at scale 1). Candidate 1's six are those measured for it as stage
#               29's candidate 3 (18.255, 15.047, 11.109, 18.193, 6.367, 51.484); its two misaligned
#               figures are measured with the same command as every other candidate's:
#               research/scripts/score_synthetic_families.py --weights FILE --sets room_32,room_vga,motorcycle,
#                   driving_full,driving_kitti_24,clutter_18,room_vga_dy1,driving_kitti_24_dy1
#   score       the mean of the eight; lowest wins. A candidate whose Motorcycle figure is above 14.0 %
#               is out unless all are. Cones is used for no choice: measured after it, for reporting.
#   half-way    candidate 4 is scored on the two misaligned sets when it is written. If neither
#               improves on candidate 1 by at least 1.0 point, the run stops there.
#               (Written when it was scored, after the run had passed step 190: candidate 4, step 120,
#               scored room_vga_dy1 32.351 and driving_kitti_24_dy1 18.289 against 32.807 and 20.166;
#               the second moved by 1.9 points, so the run went on to step 240. Scores: 1 21.679,
#               2 21.648, 3 21.482, 4 21.924; candidate 3, the mean of the shipped file and step 240, is
#               shipped.)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 100, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6}}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 101, layout: room}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 102, layout: driving,
                road_disp: [50, 110]}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 103, layout: driving}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 104, num_objects: [40, 90],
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
    vertical_jitter: {max_shift: 1.5, prob: 0.5}
train:
  batch_size: 4
  steps: 240
  max_minutes: 40
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 100
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 40
  keep_checkpoints: 20
