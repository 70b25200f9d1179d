# LightStereo-S, tenth mixed stage: surfaces painted with 768 photographic textures besides
# scikit-image's 17, fine-tuned from the shipped `synthetic` weights (the result of
# lightstereo_s_synthetic_clutter.yaml).
#
#   apt-get download 0ad-data && dpkg-deb -x 0ad-data_*.deb /tmp/0ad
#   unzip -q /tmp/0ad/usr/share/games/0ad/mods/public/public.zip \
#       'art/textures/terrain/types/*' 'art/textures/skins/structural/*' -d /tmp/0ad/public
#   python scripts/prepare_textures.py /tmp/0ad/public data/textures_0ad --keep-duplicates  # 768 written
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_photos.yaml --out runs/s_photos
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: every photo texture the weights have seen is a crop of one of 17 photographs (an
# astronaut, a cat, coffee, coins, a page of text ...); the rest are procedural patterns in saturated
# colours. Real frames are made of stone, plaster, asphalt, brick, wood, grass and gravel, which the
# generator has never painted; the weights fail on real driving frames and plain rooms and do well on
# synthetic ones. 0 A.D.'s terrain and building textures (CC-BY-SA 3.0, Wildfire Games) are photographs
# of such surfaces. Here half of the photo textures come from them, and photo textures are twice as
# common against the patterns (SyntheticStereo photo_dir, photo_share 0.5). The mix is stage 30's (the
# last one whose check passed; stage 31's extra clutter did not move clutter), with new seeds; 400 steps,
# peak learning rate 2e-4, crops 288 x 576, batch 4. The validation sets are unchanged (scikit-image's
# photographs only): a gain there, or on the real Motorcycle pair, is what the rule can see.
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
#               Candidate 1's eight are those measured for it as stage 31's candidate 3 (score 21.254).
#   score       the mean of the eight; lowest wins. A candidate whose Motorcycle figure is above 14.0 %
#               is out unless all are. Cones is used for no choice: measured after it, for reporting.
#   half-way    candidate 4 is scored on the eight when it is written (training paused meanwhile). If
#               its score is not below candidate 1's (21.254), the run stops there.
#               (Written when it was scored: candidate 4, step 200, scored 21.037, so the run went on.)
#   outcome     (written after the scores) 1: 21.254, 2: 20.654, 3: 20.747, 4: 21.037; candidate 2,
#               the last step, is shipped (Motorcycle 10.08 %).
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 120, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 121, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 122, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 123, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 124, num_objects: [40, 90],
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
  seed: 120
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
