# LightStereo-S, eleventh mixed stage: stage 32's photographic textures at 70 % of the photo draws
# instead of 50 %, fine-tuned from the shipped `synthetic` weights (the result of
# lightstereo_s_synthetic_photos.yaml).
#
#   apt-get download 0ad-data && dpkg-deb -x 0ad-data_*.deb /tmp/0ad
#   unzip -q /tmp/0ad/usr/share/games/0ad/mods/public/public.zip \
#       'art/textures/terrain/types/*' 'art/textures/skins/structural/*' -d /tmp/0ad/public
#   python scripts/prepare_textures.py /tmp/0ad/public data/textures_0ad --keep-duplicates  # 768 written
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_photos2.yaml --out runs/s_photos2
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: stage 32 (50 % of the photo textures from 0 A.D.'s 768) moved every family but
# clutter in 400 steps: the eight-set score 21.254 -> 20.654, Motorcycle 10.77 -> 10.08 %, KITTI
# geometry 6.45 -> 5.88 %, rooms at 640 x 480 15.20 -> 15.29 %, the rows-off sets 1-2 points. This
# stage gives the real textures a larger share (photo_share 0.7), new seeds, 300 steps, the same mix
# and learning rate.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50;
#   sets        stage 30's eight, as in lightstereo_s_synthetic_photos.yaml; candidate 1's are those
#               measured for it as stage 32's candidate 2 (score 20.654).
#   score       the mean of the eight; lowest wins. A candidate whose Motorcycle figure is above 14.0 %
#               is out unless all are. Cones is used for no choice: measured after it, for reporting.
#   half-way    none: the run is short.
#   outcome     (written after the scores) 1: 20.654, 2: 20.990, 3: 20.670; candidate 1, stage 32's
#               file, stays shipped.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 130, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.7}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 131, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.7}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 132, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.7}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 133, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.7}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 134, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_0ad, photo_share: 0.7}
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
  steps: 300
  max_minutes: 45
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 130
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
