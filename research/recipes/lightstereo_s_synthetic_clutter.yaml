# LightStereo-S, ninth mixed stage: dense clutter at 40 % of the samples (half of it at SceneFlow's
# 960 x 540), fine-tuned from the shipped `synthetic` weights (the result of
# lightstereo_s_synthetic_vjitter.yaml).
#
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_clutter.yaml --out runs/s_clutter
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: of the families, dense clutter is furthest from its target (SceneFlow-type frames,
# EPE under 3 px): clutter_18 scores bad-3 51.6 %, EPE 11.9 px, with the shipped file, and
# FlyingThings-like renders at 960 x 540 (an exploration seed) EPE 3.65 px. Occluded pixels carry 62 %
# of clutter's EPE, and it has been 15 % of the samples since stage 25, rendered at 352 x 640 only.
# This stage raises it to 40 %: the 352 x 640 clutter at 20 % and the same clutter rendered at 540 x 960
# at 20 % (SceneFlow's frame size), new seeds for every family; the other families share the rest (stage 30's first-stage mix 15 %,
# rooms at 640 x 480 15 %, driving with KITTI's geometry 20 %, the wide rig 10 %), and
# vertical_jitter stays. 600 steps, peak learning rate 2e-4,
# crops 288 x 576, batch 4.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint nearest half of train.steps (step 300), exported as 2;
#   sets        stage 30's eight (room_32, room_vga, motorcycle, driving_full, driving_kitti_24,
#               clutter_18, room_vga_dy1, driving_kitti_24_dy1, each at its scale), with
#               research/scripts/score_synthetic_families.py --weights FILE --sets room_32,room_vga,motorcycle,
#                   driving_full,driving_kitti_24,clutter_18,room_vga_dy1,driving_kitti_24_dy1
#               Candidate 1's eight are those measured for it as stage 30's candidate 3 (score 21.482).
#   score       the mean of the eight; lowest wins. A candidate whose Motorcycle figure is above 14.0 %
#               is out unless all are. Cones is used for no choice: measured after it, for reporting.
#   half-way    candidate 4 is scored on clutter_18 when it is written. If it does not improve on
#               candidate 1 (bad-3 51.599 %) by at least 1.0 point, the run stops there.
#               (Written when it was scored: candidate 4, step 300, scored clutter_18 bad-3 51.240 %,
#               EPE 10.965 px, against 51.599 % and 11.857 px; 0.36 point, so the run was stopped, at
#               step 362, the step it had reached while candidate 4 was exported and scored.)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 110, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6}}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 111, layout: room}
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 112, layout: driving,
                road_disp: [50, 110]}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 113, layout: driving}
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 114, num_objects: [40, 90],
                far_background: 0.2}
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 540, width: 960, max_disp: 192, seed: 115, num_objects: [40, 90],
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
    vertical_jitter: {max_shift: 1.5, prob: 0.5}
train:
  batch_size: 4
  steps: 600
  max_minutes: 95
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 110
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
