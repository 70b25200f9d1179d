# LightStereo-S, fourteenth mixed stage: a sensor's noise as cameras make it (mostly common to the
# three channels, all of it on grey frames), fine-tuned from the shipped `synthetic` weights (the
# result of lightstereo_s_synthetic_photos.yaml, stage 32).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_noise.yaml --out runs/s_noise
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: every validation frame is a noise-free render, and on those the weights match
# surfaces whose texture is a level or two of grey. Measured before this recipe with stage 32's file
# (16 rooms at 640x480, seed 2800044, the `room_vga` frames; 24 KITTI-geometry frames, seed 2800027):
# Gaussian noise of 1.5 grey levels per pixel, the same in the three channels and independent between
# the views, takes the rooms from bad-2 17.0 % to 33.7 % at scale 1 (15.3 -> 42.2 % at `auto`), 3
# levels to 54.1 % (63.6 % at `auto`); 2 levels take the driving frames from D1 5.9 % to 9.5 %. Noise
# drawn per channel, as the camera effects have drawn it so far, hurts less (3 levels: 38.3 % at scale
# 1): the network averages the channels. Every real camera adds such noise, and a grey-level camera's
# three channels carry one and the same draw; the failure reported on a grey camera's rooms (walls in
# blotches that follow the image) is what matching noise looks like. Antialiasing was checked the same
# way and does not matter (the same rooms rendered at 2x and box-filtered: 15.23 % against 15.29 %).
# Here the camera effects draw 80 % of the noise variance common to the channels (`luma_share` 0.8;
# grey renders get only the common draw and stay grey), on 90 % of the crops instead of 80 %, with read
# noise up to 4 levels instead of 3 and shot noise up to 0.08 instead of 0.05. Everything else is stage
# 32's recipe with new seeds: 0 A.D.'s textures, photo_share 0.5, 400 steps, peak learning rate 2e-4,
# crops 288 x 576, batch 4.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint of step 200 (half of train.steps), exported as 2;
#   sets        stage 30's eight (room_32, room_vga, motorcycle, driving_full, driving_kitti_24,
#               clutter_18, room_vga_dy1, driving_kitti_24_dy1) and two new ones, the same frames as
#               room_vga (at `auto`) and driving_kitti_24 (scale 1) with Gaussian sensor noise of 2 grey
#               levels common to the three channels (SyntheticStereo sensor_noise=2.0): room_vga_n2 and
#               driving_kitti_24_n2, with
#               research/scripts/score_synthetic_families.py --weights FILE --sets room_32,room_vga,motorcycle,
#                   driving_full,driving_kitti_24,clutter_18,room_vga_dy1,driving_kitti_24_dy1,
#                   room_vga_n2,driving_kitti_24_n2
#               Candidate 1's eight are those measured for it as stage 32's candidate 2 (score 20.654);
#               its two new ones are measured once, before candidate 4 is scored.
#   score       the mean of the ten; lowest wins. A candidate whose Motorcycle figure is above 14.0 %
#               is out unless all are. Cones is used for no choice: measured after it, for reporting.
#   half-way    candidate 4 is scored on the ten when it is written (training paused meanwhile). The
#               run goes on only if the change moves what it aims at and the rest holds: the mean of
#               candidate 4's two noisy figures at least 2.0 points below candidate 1's, and candidate
#               4's mean of the eight at most 1.0 point above 20.654 (mid-schedule checkpoints of the
#               last stages were 0.4-0.9 point above their stage's end). Otherwise the run stops
#               there, and candidates 2 and 3 are made from that checkpoint.
#               (Written when it was scored: candidate 1's noisy figures 52.976 and 9.771 (mean 31.373);
#               candidate 4, step 200: 48.214 and 10.441 (mean 29.328, 2.05 below), its eight 22.460,
#               1.81 above 20.654; so the run was stopped, at step 235; candidates 2 and 3 are step
#               200's checkpoint.)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 160, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 161, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 162, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 163, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 164, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_0ad, photo_share: 0.5}
  epoch_size: 20000
  val: null
  num_workers: 1
  augment:
    crop: [288, 576]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 4.0, shot: 0.08, noise_prob: 0.9,
             luma_share: 0.8, jpeg_quality: [60, 95], jpeg_prob: 0.2}
    scale: false
    vertical_jitter: {max_shift: 1.5, prob: 0.5}
train:
  batch_size: 4
  steps: 400
  max_minutes: 90
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 160
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
