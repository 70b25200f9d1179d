# LightStereo-S, twelfth mixed stage: 1545 photographic textures (0 A.D.'s 757 distinct ones and
# 788 from TORCS's race tracks) instead of 0 A.D.'s alone, fine-tuned from the shipped `synthetic`
# weights (the result of lightstereo_s_synthetic_photos.yaml, stage 32).
#
#   apt-get download 0ad-data torcs-data
#   dpkg-deb -x 0ad-data_*.deb /tmp/0ad && dpkg-deb -x torcs-data_*.deb /tmp/torcs
#   unzip -q /tmp/0ad/usr/share/games/0ad/mods/public/public.zip \
#       'art/textures/terrain/types/*' 'art/textures/skins/structural/*' -d /tmp/0ad/public
#   python scripts/prepare_textures.py /tmp/0ad/public /tmp/torcs/usr/share/games/torcs/tracks \
#       data/textures_mix                                      # 1545 written, 185 duplicate
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_textures.yaml --out runs/s_textures
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: stage 32's only change, 0 A.D.'s photographs of stone, plaster, brick, wood, ground
# and grass as textures, moved the real Motorcycle pair and the KITTI-geometry frames; stage 33 (the
# same 768 textures, drawn more often) did not. So the texture set, not its share, is what to grow.
# 0 A.D. has no town: TORCS's tracks (GPL-2+, Bernhard Wymann, Eric Espie and others) add photographs of
# facades, windows, shutters, concrete, asphalt, kerbs, fences, grass and far panoramas, the surfaces of
# a driving frame and of plain rooms. Everything else is stage 32's recipe, with new seeds: stage 30's
# mix, photo_share 0.5, 400 steps, peak learning rate 2e-4, crops 288 x 576, batch 4.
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
#   score       the mean of the eight; lowest wins. A candidate whose Motorcycle figure is above 14.0 %
#               is out unless all are. Cones is used for no choice: measured after it, for reporting.
#   half-way    candidate 4 is scored on the eight when it is written (training paused meanwhile). If
#               its score is not below candidate 1's (20.654), the run stops there, and candidates 2
#               and 3 are made from that checkpoint.
#               (Written when it was scored: candidate 4, step 200, scored 21.525, so the run was stopped,
#               at step 220; candidates 2 and 3 are step 200's checkpoint.)
#   outcome     (written after the scores) 1: 20.654, 2 = 4: 21.525, 3: 20.773; candidate 1, stage 32's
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
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 140, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_mix, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 141, layout: room,
                photo_dir: data/textures_mix, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 142, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_mix, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 143, layout: driving,
                photo_dir: data/textures_mix, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 144, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_mix, photo_share: 0.5}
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
  seed: 140
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
