# LightStereo-S, twentieth mixed stage: stage 41's data with the noisy 640x480 rooms twice as common,
# fine-tuned from the shipped `synthetic` weights (stage 41's file).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_noisy_rooms.yaml --out runs/s_noisy_rooms
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#   (`synthetic` names the shipped file: once another is shipped, give --set model.weights= stage 41's.)
#
# Why this data: the noisy rooms are the weakest family the stages can move. With two grey levels of
# noise the shipped file scores 25.2 % bad-2 on the 640x480 rooms against 10.1 % clean, and the last
# two stages, the first to show the network noisy crops smoothed as `predict` smooths them, moved
# them 1.2 points in 904 steps. Seen before this recipe (exploration seed 2900044, 8 noisy rooms,
# `predict`'s settings): the loss is on textured surfaces as much as on plain ones (textured bad-2
# 5.8 -> 29.9 %, plain 28.4 -> 44.9), and it is not undone by inference: without smoothing the
# network scores 41.5 % at scale 1, smoothed and upsampled 1.5x 37.9 %, 2x 48.7 % (kept at scale 1 as
# `auto` keeps it: 35.2 %). So the network still matches residual noise, which only training can
# change. In stage 41's mix one crop in eight was a noisy 640x480 room (weight 0.25, noise on half).
# Here that source weighs 0.30 and draws noise on 0.8 of its crops (its own `augment.camera`, otherwise
# the shared one), so about one crop in four is a noisy 640x480 room and one in sixteen a clean one;
# the first-stage mix gives up the 0.05 (0.25 -> 0.20; its rooms stay clean or noisy half and half).
# Everything else is stage 41's recipe with new seeds: 1e-4 peak, 600 steps, half of the crops JPEG'd,
# every crop through `predict`'s noise gates.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it is (stage 41's, copied before training to OUT/c1.safetensors;
#                   its figures: stage 41's rule, score 18.690 (18.68964); the four noisy sets
#                   room_vga_n2 25.247, driving_kitti_24_n2 5.884, room_vga_n2_jpeg85 31.096,
#                   room_vga_n1_jpeg85 26.321, mean 22.137),
#               H = the mean of 1 and the checkpoint of step 300 (half of train.steps):
#                   lightstereo export-weights OUT/c1.safetensors OUT/checkpoints/step_0000300.ckpt OUT/cH.safetensors
#                   --half --precise-bn 50,
#               E = the mean of 1 and the last step, exported the same way from last.ckpt;
#   sets        stage 41's thirteen, as `predict` runs them (`--refine lr --denoise auto`):
#               research/scripts/score_synthetic_families.py --weights FILE --refine lr --denoise auto --sets room_32,
#                   room_vga,motorcycle,driving_full,driving_kitti_24,clutter_18,room_vga_dy1,
#                   driving_kitti_24_dy1,room_vga_n2,driving_kitti_24_n2,room_vga_n2_jpeg85,
#                   room_vga_n1_jpeg85,room_vga_jpeg85
#   score       the mean of the thirteen; lowest wins. H or E replaces candidate 1 only if its score is at
#               least 0.3 point below candidate 1's and no set is more than 1.0 point above candidate 1's
#               (Motorcycle: 0.5). Cones is used for no choice.
#   half-way    H is scored when step 300 is written (training paused meanwhile). The run goes on only if
#               H's score is at least 0.1 point below candidate 1's (18.590 or lower) and the mean of its
#               four noisy sets at least 0.5 point below 22.137. Otherwise it stops there and H is the
#               stage's only candidate.
#               (Written when it was scored: H, step 300: 18.694 (18.69408: 16.98, 9.67, 8.59, 16.39, 4.35,
#               48.88; 22.81, 12.71; 25.37, 5.88, 31.35, 26.09; 13.96), 0.004 above candidate 1, its four
#               noisy sets 22.172, 0.035 above: the check failed and the run was stopped. The pause meant
#               for the scoring missed the trainer's process group, so it trained on to step 406 while H
#               was scored; nothing after step 300 was used.)
#   outcome     candidate 1, the shipped file, stays: H is its only rival and is not 0.3 below it.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 420, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.30
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 421, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
      augment:
        camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 4.0, shot: 0.08, noise_prob: 0.8,
                 luma_share: 0.8, jpeg_quality: [70, 95], jpeg_prob: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 422, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 423, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 424, num_objects: [40, 90],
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
    vertical_jitter: {max_shift: 1.5, prob: 0.5}
train:
  batch_size: 4
  steps: 600
  max_minutes: 70
  lr: 1.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 420
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
