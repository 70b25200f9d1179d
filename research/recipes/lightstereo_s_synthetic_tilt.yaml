# LightStereo-S, twenty-first mixed stage: stage 41's data with rows that tilt across the image (a
# residual rotation between the views) in the vertically jittered crops, fine-tuned from the shipped
# `synthetic` weights (stage 41's file).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_tilt.yaml --out runs/s_tilt
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#   (`synthetic` names the shipped file: once another is shipped, give --set model.weights= stage 41's.)
#
# Why this data: stage 42 (lightstereo_s_synthetic_noisy_rooms.yaml) showed the network twice as many
# noisy 640x480 rooms and did not move them (its four noisy sets 22.14 -> 22.17 at step 300), so the
# noise is left to longer training. The next weakest sets the stages can move are the pairs whose rows
# do not line up (the 640x480 rooms one pixel off: 23.0 % bad-2 against 10.1 %, rows left as they are).
# A cheap rig is rarely off by a constant: a residual rotation moves the rows by an amount that
# changes across the image, which `predict --rows fix` (one shift) cannot undo; right views sheared by
# up to 1 px at the edges cost stage 32's file 6.7 points on those rooms (21.98 % against 15.29, model
# card lineage), though it had trained on constant shifts. Since stage 30 half of the crops have had their right view moved by one shift of up to
# 1.5 px (`vertical_jitter`); here each such shift also tilts by up to 2 px from the left edge to the
# right (`max_tilt`: up to 1 px either way at the edges), so the network meets rows misaligned by
# different amounts in one crop. Everything else is stage 41's recipe with new seeds: 1e-4 peak, half
# of the crops JPEG'd, every crop through `predict`'s noise gates; 300 steps (stage 41's shipped mean
# was made at step 300; its second 300 lost).
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it is (stage 41's, copied before training to OUT/c1.safetensors;
#                   its figures: stage 41's rule, score 18.690 (18.68964)),
#               M = the mean of 1 and the last step (300):
#                   lightstereo export-weights OUT/c1.safetensors OUT/checkpoints/last.ckpt OUT/cM.safetensors
#                   --half --precise-bn 50;
#   sets        stage 41's thirteen, as `predict` runs them (`--refine lr --denoise auto`):
#               research/scripts/score_synthetic_families.py --weights FILE --refine lr --denoise auto --sets room_32,
#                   room_vga,motorcycle,driving_full,driving_kitti_24,clutter_18,room_vga_dy1,
#                   driving_kitti_24_dy1,room_vga_n2,driving_kitti_24_n2,room_vga_n2_jpeg85,
#                   room_vga_n1_jpeg85,room_vga_jpeg85
#   score       the mean of the thirteen; lowest wins. M replaces candidate 1 only if its score is at least
#               0.3 point below candidate 1's (18.389 or lower) and no set is more than 1.0 point above
#               candidate 1's (Motorcycle: 0.5). Cones is used for no choice.
#   outcome     (written after the scores) 1: 18.690, M: 19.121 (19.12104: 16.90 -> 17.42, 10.06 -> 10.25,
#               8.72 -> 8.81, 16.14 -> 16.30, 4.49 -> 4.74, 48.84 -> 48.58; 22.98 -> 23.44, 12.63 -> 12.66;
#               25.25 -> 26.12, 5.88 -> 6.22, 31.10 -> 32.15, 26.32 -> 27.37; 13.66 -> 14.49), 0.43 above
#               candidate 1: the shipped file stays.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 430, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 431, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 432, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 433, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 434, num_objects: [40, 90],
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
    vertical_jitter: {max_shift: 1.5, prob: 0.5, max_tilt: 2.0}
train:
  batch_size: 4
  steps: 300
  max_minutes: 40
  lr: 1.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 430
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
