# LightStereo-S, fifteenth mixed stage: stage 36's sensor noise at half its peak learning rate,
# fine-tuned from the shipped `synthetic` weights (the result of lightstereo_s_synthetic_photos.yaml,
# stage 32).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_noise2.yaml --out runs/s_noise2
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why: stage 36 (lightstereo_s_synthetic_noise.yaml) moved the family it aimed at (the noisy 640x480
# rooms 52.98 -> 48.21 % bad-2 at its step 200) but its clean sets lost 1.81 points at a learning
# rate still half its 2e-4 peak, and its half-way check stopped it. Here the same data (new seeds) is
# trained at a peak of 1e-4 for 300 steps, so that the weights move less away from what they do on
# clean frames.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights): stage 36's, with
# its ten sets and score, its candidates 1-3 (1 = the shipped file, ten-set score 22.800: its eight
# 20.654 and its noisy two 52.976 and 9.771 as measured for stage 36), and
#   half-way    candidate 4 is the checkpoint of step 150 (half of train.steps), scored on the ten when
#               it is written (training paused meanwhile). The run goes on only if the mean of its two
#               noisy figures is at least 2.0 points below 31.373 and its mean of the eight at most 1.0
#               point above 20.654. Otherwise the run stops there, and candidates 2 and 3 are made from
#               that checkpoint.
#               (Written when it was scored: candidate 4, step 150: noisy 48.632 and 9.238 (mean 28.935,
#               2.44 below), its eight 21.565 (0.91 above); the run went on.)
#   outcome     (written after the scores) 1: 22.800, 2: 22.866, 3: 22.779; candidate 3, the mean of
#               stage 32's file and the last step, is shipped (Motorcycle 10.49 %).
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 170, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 171, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 172, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 173, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 174, num_objects: [40, 90],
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
  steps: 300
  max_minutes: 90
  lr: 1.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 170
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
