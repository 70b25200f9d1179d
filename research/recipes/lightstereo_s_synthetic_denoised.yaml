# LightStereo-S, eighteenth mixed stage: noisy plain crops smoothed as `predict` smooths them
# (`denoise="auto"`), so that the network trains on what it is shown at inference; fine-tuned from
# the shipped `synthetic` weights as they were then (stage 37's file; `synthetic` names stage 41's
# since, so give --set model.weights=s37.safetensors to run it again as it ran).
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad)
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_denoised.yaml --out runs/s_denoised
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: since "Denoising noisy plain pairs, gated by either estimate" (research/lineage.md),
# `predict` smooths both views of a noisy plain pair within their edges before the network. No stage
# trained on such views: stages 36-39 showed the network raw noise (and JPEG'd noise), which it is
# never shown on those pairs now. The noisy rooms still score 26.5 % bad-2 against 10.8 % clean. Here
# every crop meets `predict`'s two noise gates after the camera effects (`augment.denoise`, the
# `Denoise` transform: the left view's estimate, else the one between the views read with the true
# disparity) and a gated crop is smoothed for the gate's noise exactly as `predict` would smooth it.
# Noise is drawn on half of the crops (stage 37: 90 %), so that about half of the crops stay as clean
# as the clean validation sets (12 crops per source, measured before any figure: with stage 37's 90 %,
# 9-11 of 12 room and driving crops and 5 of 12 clutter crops are gated; with 50 %, 4-7 of 12 and 2
# of 12, 25 of 60 in all). Everything else is stage 37's recipe with new seeds: the same mix, peak
# learning rate 1e-4, 600 steps.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it is (copied before training to OUT/c1.safetensors),
#               2 = the last step:  lightstereo export-weights OUT/checkpoints/last.ckpt c2.safetensors
#                   --half --precise-bn 50,
#               3 = the mean of 1 and 2:  lightstereo export-weights c1.safetensors
#                   OUT/checkpoints/last.ckpt c3.safetensors --half --precise-bn 50,
#               4 = the checkpoint of step 300 (half of train.steps), exported as 2;
#   sets        the thirteen of the refinement's rules, as `predict` runs them (`--refine lr --denoise auto`):
#               research/scripts/score_synthetic_families.py --weights FILE --refine lr --denoise auto --sets room_32,
#                   room_vga,motorcycle,driving_full,driving_kitti_24,clutter_18,room_vga_dy1,
#                   driving_kitti_24_dy1,room_vga_n2,driving_kitti_24_n2,room_vga_n2_jpeg85,
#                   room_vga_n1_jpeg85,room_vga_jpeg85
#               Candidate 1's are those of the rule "The strip's support, after the check's constants"
#               (research/lineage.md): score 19.164; the four noisy sets (room_vga_n2 26.492,
#               driving_kitti_24_n2 6.052, room_vga_n2_jpeg85 32.449, room_vga_n1_jpeg85 26.731) mean
#               22.931; the other nine mean 17.490; Motorcycle 9.049.
#   score       the mean of the thirteen; lowest wins. A candidate other than 1 replaces it only if its
#               score is at least 0.3 point below candidate 1's and no set is more than 1.0 point above
#               candidate 1's (Motorcycle: 0.5). Cones is used for no choice.
#   half-way    candidate 4 is scored on the thirteen when it is written (training paused meanwhile). The
#               run goes on only if the mean of its four noisy sets is at least 1.5 points below 22.931
#               and the mean of its other nine at most 0.5 point above 17.490. Otherwise the run stops
#               there, and candidates 2 and 3 are made from that checkpoint.
#               (Written when it was scored: candidate 4, step 300: the four noisy sets 25.589, 6.392,
#               31.814, 26.371, mean 22.542, 0.39 below 22.931 where 1.5 was asked; the other nine
#               17.433, 0.06 below; score 19.005. The run was stopped, at step 304; candidate 2 is
#               candidate 4.)
#   outcome     (written after the scores) 1: 19.164 (19.16386), 2 = 4: 19.005, 3: 18.864 (18.86419):
#               0.29968 below candidate 1 where 0.3 was asked; candidate 1, the shipped file, stays shipped.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 400, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 401, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 402, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 403, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 404, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_0ad, photo_share: 0.5}
  epoch_size: 20000
  val: null
  num_workers: 1
  augment:
    crop: [288, 576]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    camera: {blur: 1.0, blur_prob: 0.5, shading: 0.15, shading_prob: 0.5, noise: 4.0, shot: 0.08, noise_prob: 0.5,
             luma_share: 0.8, jpeg_quality: [60, 95], jpeg_prob: 0.2}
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
  seed: 400
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
