# LightStereo-S, seventeenth mixed stage: stage 37's camera noise with most of the noisy crops then
# JPEG-compressed, as a cheap camera's MJPEG stream delivers its frames; fine-tuned from the shipped
# `synthetic` weights (stage 37's file).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_jpeg.yaml --out runs/s_jpeg
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: `auto` now answers noisy plain frames at scale 1, compressed or not, and there the
# network still matches the noise: the 640x480 rooms with 2 grey levels of noise score 33.70 % bad-2
# refined, 41.36 % once JPEG'd at quality 85, against 14.38 % clean. Stages 36-37 showed the network
# noise on 90 % of the crops but compressed only a fifth of them (quality 60-95); here 60 %
# (quality 70-95, the range of webcams' MJPEG), so that noise as JPEG leaves it, blocky and stripped
# of its finest detail, is common. Everything else is stage 37's recipe with new seeds: the same mix,
# peak learning rate 1e-4, 300 steps.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it is (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint of step 150 (half of train.steps), exported as 2;
#   sets        the eleven of the rule on the JPEG-robust gate, as `predict` runs them (refined):
#               research/scripts/score_synthetic_families.py --weights FILE --refine on --sets room_32,room_vga,
#                   motorcycle,driving_full,driving_kitti_24,clutter_18,room_vga_dy1,driving_kitti_24_dy1,
#                   room_vga_n2,driving_kitti_24_n2,room_vga_n2_jpeg85
#               Candidate 1's are those of that rule (research/lineage.md, "A noise gate that
#               JPEG does not fool", H2: score 21.779; room_vga_n2 33.697 and room_vga_n2_jpeg85
#               41.358, mean 37.528; the mean of the other nine 18.279).
#   score       the mean of the eleven; lowest wins, and a candidate other than 1 must be at least 0.2
#               point below candidate 1 to replace it. A candidate whose Motorcycle figure is more than
#               1.0 point above candidate 1's (9.961) is out. Cones is used for no choice.
#   half-way    candidate 4 is scored on the eleven when it is written (training paused meanwhile). The
#               run goes on only if the mean of its room_vga_n2 and room_vga_n2_jpeg85 is at least 2.0
#               points below 37.528 and the mean of its other nine at most 0.5 point above 18.279.
#               Otherwise the run stops there, and candidates 2 and 3 are made from that checkpoint.
#               (Written when it was scored: candidate 4, step 150: room_vga_n2 33.732 and
#               room_vga_n2_jpeg85 40.377, mean 37.055, 0.47 below 37.528 where 2.0 was asked; the other
#               nine 18.512, 0.23 above; score 21.883. The run was stopped, at step 154; candidate 2 is
#               candidate 4.)
#   outcome     (written after the scores) 1: 21.779, 2 = 4: 21.883, 3: 21.677 (0.10 below, 0.2 asked);
#               candidate 1, the shipped file, stays shipped.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 190, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 191, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 192, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 193, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 194, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_0ad, photo_share: 0.5}
  epoch_size: 20000
  val: null
  num_workers: 1
  augment:
    crop: [288, 576]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 4.0, shot: 0.08, noise_prob: 0.9,
             luma_share: 0.8, jpeg_quality: [70, 95], jpeg_prob: 0.6}
    scale: false
    vertical_jitter: {max_shift: 1.5, prob: 0.5}
train:
  batch_size: 4
  steps: 300
  max_minutes: 90
  lr: 1.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 190
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
