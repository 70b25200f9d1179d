# LightStereo-S, thirteenth mixed stage: a fifth of the crops shown to the network the way `auto`
# shows it a small frame (upsampled 1.4-2x after the camera effects), fine-tuned from the shipped
# `synthetic` weights (the result of lightstereo_s_synthetic_photos.yaml, stage 32).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_upsampled.yaml --out runs/s_upsampled
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: `auto` (the default scale) upsamples a 640x480 camera's frames and Middlebury-size
# pairs up to 2x before the network sees them, but every training crop was at its render's own
# resolution: the network has never seen the blur, the doubled disparities and the wider plain
# surfaces of an upsampled frame. Measured before this recipe, on 8 exploration rooms at 640x480
# (seed 2900044, stage 32's file): bad-2 15.89 % at `auto` and 15.20 % at scale 1, EPE 2.03 and
# 1.63 px: on rooms the upsampling loses what it is for. Here two new sources (10 % each) render
# rooms at 640x480 and the layered objects at 320x640, both to 96 px, and their crops are upsampled
# by 1.4-2x with the predictor's cubic interpolation after the camera effects (a camera's noise and
# blur are at its own resolution), then cropped back (`augment.upsample` of a data.train entry, on
# top of data.augment). Their share comes from the first-stage mix (0.25 -> 0.15) and the 640x480
# rooms (0.25 -> 0.15). Everything else is stage 32's recipe with new seeds: 0 A.D.'s textures,
# photo_share 0.5, 400 steps, peak learning rate 2e-4, crops 288 x 576, batch 4.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint of step 200 (half of train.steps), exported as 2;
#   sets        stage 30's eight (room_32, room_vga, motorcycle, driving_full, driving_kitti_24,
#               clutter_18, room_vga_dy1, driving_kitti_24_dy1, each at its scale), with
#               research/scripts/score_synthetic_families.py --weights FILE --sets room_32,room_vga,motorcycle,
#                   driving_full,driving_kitti_24,clutter_18,room_vga_dy1,driving_kitti_24_dy1
#               Candidate 1's eight are those measured for it as stage 32's candidate 2 (score 20.654).
#               Three of the eight run at `auto` (room_vga, room_vga_dy1, Motorcycle): those can see
#               the change.
#   score       the mean of the eight; lowest wins. A candidate whose Motorcycle figure is above 14.0 %
#               is out unless all are. Cones is used for no choice: measured after it, for reporting.
#   half-way    candidate 4 is scored on the eight when it is written (training paused meanwhile). If
#               its score is not below candidate 1's (20.654), the run stops there, and candidates 2
#               and 3 are made from that checkpoint.
#               (Written when it was scored: candidate 4, step 200, scored 21.109, so the run was stopped,
#               at step 243; candidates 2 and 3 are step 200's checkpoint.)
#   outcome     (written after the scores) 1: 20.654, 2 = 4: 21.109, 3: 20.692; candidate 1, stage 32's
#               file, stays shipped.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 150, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 151, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      label: rooms_upsampled
      weight: 0.10
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 96, seed: 152, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
      augment: {upsample: {factor: [1.4, 2.0], max_disp: 192}}
    - name: synthetic
      label: objects_upsampled
      weight: 0.10
      options: {num_samples: 200000, height: 320, width: 640, max_disp: 96, seed: 153, num_objects: [10, 45],
                far_background: 0.5, photo_dir: data/textures_0ad, photo_share: 0.5}
      augment: {upsample: {factor: [1.4, 2.0], max_disp: 192}}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 154, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 155, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 156, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_0ad, photo_share: 0.5}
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
  steps: 400
  max_minutes: 90
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 150
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
