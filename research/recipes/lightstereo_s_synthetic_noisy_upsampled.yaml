# LightStereo-S, sixteenth mixed stage: stage 37's camera noise, and a fifth of the crops upsampled
# after it as `auto` upsamples a small camera's frames, fine-tuned from the shipped `synthetic` weights
# (the result of lightstereo_s_synthetic_noise2.yaml, stage 37).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_noisy_upsampled.yaml --out runs/s_noisy_up
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: the noisy 640x480 rooms are the family furthest from its target. Refined, they score
# 43.60 % bad-2 at `auto` and 33.70 % at scale 1 with the shipped file: `auto` upsamples them 1.4-2x, and
# upsampled sensor noise becomes blobs a few pixels wide that the network matches as texture. Stage 37
# taught it a camera's noise only at the render's own resolution, and stage 35 upsampled crops whose
# noise was at most 3 levels on 80 % of them, drawn per channel. Here two sources (rooms at 640x480,
# 15 %, and the layered objects at 320x640, 5 %, both to 96 px) have their crops upsampled by 1.4-2x
# after stage 37's camera effects (read noise to 4 levels, 80 % common to the channels, on 90 % of the
# crops), so the network sees the noise the way `auto` shows it. Their share comes from the first-stage
# mix (0.25 -> 0.20), the 640x480 rooms (0.25 -> 0.15) and the driving sources (0.35 -> 0.30).
# Everything else is stage 37's recipe with new seeds: peak learning rate 1e-4, 300 steps.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it was (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint of step 150 (half of train.steps), exported as 2;
#   sets        stage 37's ten, as `predict` runs them (refined):
#               research/scripts/score_synthetic_families.py --weights FILE --refine on --sets room_32,room_vga,
#                   motorcycle,driving_full,driving_kitti_24,clutter_18,room_vga_dy1,driving_kitti_24_dy1,
#                   room_vga_n2,driving_kitti_24_n2
#               Candidate 1's are those measured for it with the plane's fill (research/lineage.md,
#               "Following the surface's slope", column D: score 20.812; room_vga_n2 43.601; the mean of
#               the other nine 18.280).
#   score       the mean of the ten; lowest wins, and a candidate other than 1 must be at least 0.2 point
#               below candidate 1 to replace it. A candidate whose Motorcycle figure is more than 1.0 point
#               above candidate 1's (9.961) is out. Cones is used for no choice: measured after it.
#   half-way    candidate 4 is scored on the ten when it is written (training paused meanwhile). The run
#               goes on only if its room_vga_n2 is at least 2.0 points below 43.601 and the mean of its
#               other nine at most 0.5 point above 18.280. Otherwise the run stops there, and candidates 2
#               and 3 are made from that checkpoint.
#               (Written when it was scored: candidate 4, step 150: room_vga_n2 43.624, 0.02 above 43.601
#               where 2.0 below was asked; the other nine 18.605, 0.33 above; score 21.107. The run was
#               stopped, at step 153; candidate 2 is candidate 4.)
#   outcome     (written after the scores) 1: 20.812, 2 = 4: 21.107, 3: not scored (the machine was shut
#               down while it was exported, and step 150's checkpoint was lost with it); candidate 1,
#               the shipped file, stays shipped: no candidate was shown 0.2 point below it.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.20
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 180, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 181, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      label: rooms_upsampled
      weight: 0.15
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 96, seed: 185, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
      augment: {upsample: {factor: [1.4, 2.0], max_disp: 192}}
    - name: synthetic
      label: objects_upsampled
      weight: 0.05
      options: {num_samples: 200000, height: 320, width: 640, max_disp: 96, seed: 186, num_objects: [10, 45],
                far_background: 0.5, photo_dir: data/textures_0ad, photo_share: 0.5}
      augment: {upsample: {factor: [1.4, 2.0], max_disp: 192}}
    - name: synthetic
      weight: 0.22
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 182, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.08
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 183, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 184, num_objects: [40, 90],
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
  seed: 180
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
