# LightStereo-S, seventh mixed stage: rooms at a camera's own size (640 x 480), fine-tuned from the
# shipped `synthetic` weights (the result of lightstereo_s_synthetic_kitti.yaml).
#
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_rooms.yaml --out runs/s_rooms
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: the grey-level camera of issue 28 gives 640 x 480 frames of plain rooms, and there the
# shipped file's walls and floors come out as blotches that follow the image texture. Every room it has
# trained on was rendered at 288 x 512, and `auto` upsamples a 640 x 480 room up to 2x: at inference a
# plain wall spans two to four times the pixels, and the disparity range, of any wall it trained on.
# Rendered at 640 x 480 (the new `room_vga` set), grey rooms lit by a lamp near a white wall come out
# as noisy patches with no floor gradient, as on the real frames. The KITTI-geometry driving set of 24
# frames is at 6.35 % D1 (SGBM 30.92 %), so this stage moves batch share from driving to rooms:
#   A (0.25) the first stage's mix at 288 x 512, max_disp 128 (default 0.25, driving 0.15, room 0.6),
#   V (0.25) rooms rendered at 480 x 640, max_disp 128 (grey in 35 % of them, as every room), cropped,
#   K (0.25) whole 375 x 1242 driving frames with the bottom row at 50-110 px (KITTI's geometry),
#   B (0.10) whole 375 x 1242 driving frames of the wide rig (150-200 px),
#   C (0.15) dense clutter: the default family with 40-90 objects at 352 x 640, disparities to 191 px.
# Rooms go from 18 % of the samples to 40 %. Crops 288 x 576, batch 4, peak learning rate 2e-4 (3e-4
# cost about half a point by mid-run in stage 26's control), 300 steps.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights and before any
# figure of the new room_vga set):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps (step 150), exported as 2;
#   sets        the larger sets (research/scripts/score_synthetic_families.py): (r) room_32 bad-2 (scale 1),
#               (v) room_vga bad-2 (`--scale auto`, always), (m) Motorcycle bad-2 (`--scale auto`),
#               (e) driving_full D1 (scale 1), (k) driving_kitti_24 D1 (scale 1), (c) clutter_18 bad-3
#               (scale 1, its EPE reported). Every candidate, candidate 1 included, is measured with the
#               same command:
#               research/scripts/score_synthetic_families.py --weights FILE
#                   --sets room_32,room_vga,motorcycle,driving_full,driving_kitti_24,clutter_18
#   score       the mean of the six; lowest wins. A candidate whose Motorcycle figure is above 14.0 % is
#               out unless all are. The Cones pair is used for no choice: measured after it, for
#               reporting; so are the small sets of earlier rules (room, clutter, driving_kitti).
#   half-way    candidate 4 is scored on (r) and (v) when it is written. If neither improves on
#               candidate 1 by at least 1.0 point, the run stops there: the data, not the length, is
#               what to change next.
#               (Written when it did: candidate 4, step 150, scored (r) 18.558 and (v) 16.073 against
#               19.554 and 15.495: (r) moved by 0.996 point, short of 1.0, (v) got worse, so the run was
#               stopped (SIGTERM, step 190: candidate 2). Scores: 1 20.285, 2 20.271, 3 20.076, 4 20.965;
#               candidate 3, the mean of the shipped file and step 190, is shipped.)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 90, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6}}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 91, layout: room}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 92, layout: driving,
                road_disp: [50, 110]}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 93, layout: driving}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 94, num_objects: [40, 90],
                far_background: 0.2}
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
    vertical_jitter: false
train:
  batch_size: 4
  steps: 300
  max_minutes: 60
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 90
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
