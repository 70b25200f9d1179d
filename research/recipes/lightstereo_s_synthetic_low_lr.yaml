# LightStereo-S, twenty-second mixed stage: stage 41's data and schedule at a third of its peak learning
# rate, fine-tuned from the shipped `synthetic` weights (stage 41's file).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_low_lr.yaml --out runs/s_low_lr
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#   (`synthetic` names the shipped file: once another is shipped, give --set model.weights= stage 41's.)
#
# Why this schedule: stages 42 and 43 changed the data and lost or stood still, and both restarted a
# 1e-4 one-cycle schedule from the shipped file, which was itself made at a 1e-4 peak. Stage 26's
# control run put such a restart at about half a point of one set by mid-run, about what 300 steps
# have gained since stage 37; stage 41's second 300 steps lost on the noisy sets what its first 300
# had gained. If the restart's jolt is what eats the gain, a lower peak should keep more of it:
# stage 41's recipe exactly (its data, 600 steps, every crop through `predict`'s noise gates, half
# JPEG'd), new seeds, a 3e-5 peak (a third of stage 41's). Nothing about the data changes, so this
# stage tests the schedule alone. Looked at before this header, on exploration seeds only (2900044,
# 8 noisy rooms as `predict` runs them, 35.2 % bad-2): no inference setting moves the noisy rooms by
# more than a point (OpenCV's non-local means in place of the edge-aware smoothing 35.3-35.4 %; the
# smoothing's sigma_s 2-16 px and range 2-8x the noise 34.5-50.2 %; the refinement's reach, power,
# edge step and keep-low 34.6-36.4 %), so the noisy rooms are left to the weights.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it is (stage 41's, copied before training to OUT/c1.safetensors;
#                   its figures: stage 41's rule, score 18.690 (18.68964)),
#               L = the last step (600, or the last checkpoint when max_minutes stops it first):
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
#   outcome     (written after the scores) 1: 18.690, L: 18.875 (18.87530: 16.86, 10.04, 8.50, 16.48, 4.76,
#               48.34; 22.70, 12.71; 26.11, 6.32, 32.32, 26.82; 13.42), M: 18.803 (18.80320: 16.85, 9.95,
#               8.60, 16.28, 4.61, 48.53; 22.88, 12.74; 25.84, 6.10, 31.70, 26.81; 13.54); neither is 0.3
#               below candidate 1: the shipped file stays.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 440, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 441, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 442, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 443, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 444, num_objects: [40, 90],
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
  max_minutes: 55
  lr: 3.0e-5
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 440
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
