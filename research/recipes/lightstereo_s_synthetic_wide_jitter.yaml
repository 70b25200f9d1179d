# LightStereo-S, twenty-third mixed stage: stage 41's data with the right views moved vertically by up to
# 2.5 px (not 1.5) in 60 % of the crops (not half), fine-tuned from the shipped `synthetic` weights
# (stage 41's file).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_wide_jitter.yaml --out runs/s_wide_jitter
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#   (`synthetic` names the shipped file: once another is shipped, give --set model.weights= stage 41's.)
#
# Why this data: the one data change since stage 29 that moved a family by many points at once is
# stage 30's `vertical_jitter` (the 640x480 rooms one pixel off: 32.8 -> 18.8 % in 240 steps); since then
# every stage has kept its range (up to 1.5 px, half of the crops), and the misaligned sets are still
# the weakest after the noisy ones (room_vga_dy1 23.0 % against 10.1 aligned, driving_kitti_24_dy1 D1
# 12.6 % against 4.5). Looked at before this header, on exploration seeds only (2900044, 8 rooms at
# 640x480, the shipped file, unrefined, bad-2): aligned 15.7 % at scale 1, right view 1 / 2 / 2.5 px
# lower 26.0 / 46.3 / 57.1 %; at `auto` 16.4 % aligned and 28.8 % one pixel off. `auto` upsamples
# these rooms up to 2x, so one pixel of the camera is two for the network, beyond the trained range,
# and even within it one pixel costs ten points. Here the range reaches 2.5 px and 60 % of the crops
# are moved (|dy| >= 1 px in 36 % of them, against 17 % before); everything else is stage 41's recipe
# with new seeds (1e-4 peak, half of the crops JPEG'd, every crop through `predict`'s noise gates), 300
# steps (stage 41's shipped mean was made at step 300).
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it is (stage 41's, copied before training to OUT/c1.safetensors;
#                   its figures: stage 41's rule, score 18.690 (18.68964)),
#               L = the last step (300, or the last checkpoint when max_minutes stops it first):
#                   lightstereo export-weights OUT/checkpoints/last.ckpt OUT/cL.safetensors --half --precise-bn 50,
#               M = the mean of 1 and the last step:
#                   lightstereo export-weights OUT/c1.safetensors OUT/checkpoints/last.ckpt OUT/cM.safetensors
#                   --half --precise-bn 50;
#   sets        stage 41's thirteen, as `predict` runs them (`--refine lr --denoise auto`):
#               research/scripts/score_synthetic_families.py --weights FILE --refine lr --denoise auto --sets room_32,
#                   room_vga,motorcycle,driving_full,driving_kitti_24,clutter_18,room_vga_dy1,
#                   driving_kitti_24_dy1,room_vga_n2,driving_kitti_24_n2,room_vga_n2_jpeg85,
#                   room_vga_n1_jpeg85,room_vga_jpeg85
#   score       the mean of the thirteen; lowest wins. L or M replaces candidate 1 only if its score is at
#               least 0.3 point below candidate 1's (18.389 or lower) and no set is more than 1.0 point
#               above candidate 1's (Motorcycle: 0.5); when both do, the lower score. Cones is used for
#               no choice.
#   outcome     (written after the scores; a 2-core AVX2-only AMD EPYC, fp32, about 6 s per step, 300 steps)
#               1: 18.690, M: 18.586 (18.58578: 16.93, 10.28, 8.64, 16.98, 4.70, 49.10; 22.46, 12.27;
#               25.03, 6.06, 30.20, 25.45; 13.52), L: 18.821 (18.82134: 17.34, 10.24, 8.69, 17.39, 5.03,
#               48.98; 22.45, 11.97; 25.95, 6.36, 30.65, 25.81; 13.82); neither is 0.3 below candidate 1:
#               the shipped file stays. The misaligned sets, which this data aimed at, moved by only 0.5-0.7
#               points (22.98 -> 22.45, 12.63 -> 11.97). On the exploration rooms at scale 1, L scores 16.2 /
#               25.8 / 44.9 % aligned / 1 / 2 px off (the shipped file 15.7 / 26.0 / 46.3): 300 steps of wider
#               jitter did not teach the network to match across rows. Candidate 1 re-scored on this machine:
#               18.690, every set as on the AVX512_BF16 machine that first scored it.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 460, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 461, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 462, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 463, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 464, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_0ad, photo_share: 0.5}
  epoch_size: 20000
  val: null
  num_workers: 1
  augment:
    crop: [288, 576]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 4.0, shot: 0.08, noise_prob: 0.5,
             luma_share: 0.8, jpeg_quality: [70, 95], jpeg_prob: 0.5}
    denoise: {prob: 1.0}
    scale: false
    vertical_jitter: {max_shift: 2.5, prob: 0.6}
train:
  batch_size: 4
  steps: 300
  max_minutes: 45
  lr: 1.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 460
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
