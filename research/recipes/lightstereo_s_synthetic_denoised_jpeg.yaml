# LightStereo-S, nineteenth mixed stage: stage 40's data with half of the crops JPEG-compressed
# (quality 70-95) before `predict`'s noise gates, continued from stage 40's averaged file.
#
#   make the texture folder as lightstereo_s_synthetic_photos.yaml's header shows (data/textures_0ad);
#   make stage 40's mean as its recipe says (runs/s_denoised/c3.safetensors), then
#   lightstereo train --config research/recipes/lightstereo_s_synthetic_denoised_jpeg.yaml --out runs/s_denoised_jpeg \
#       --set model.weights=runs/s_denoised/c3.safetensors
#   (it checkpoints; stop any time and continue with --resume auto; train.max_minutes caps one session)
#
# Why this data: stage 40 (lightstereo_s_synthetic_denoised.yaml) trained on noisy plain crops smoothed
# as `predict` smooths them and was the first noise stage whose clean sets did not lose; its mean with
# the shipped file gained on every room set (the JPEG'd clean rooms most, 14.76 -> 13.82; noisy JPEG'd
# rooms 32.45 -> 31.67) but stopped 0.0003 short of its rule's margin. A cheap camera's MJPEG stream
# compresses every frame, and `predict` smooths a JPEG'd noisy plain pair when the estimate between
# the views gates it; stage 40 compressed a fifth of its crops (quality 60-95). Here half of them
# (quality 70-95, webcams' range), so that the network sees noise as JPEG leaves it and as `predict`
# then smooths it. Everything else is stage 40's recipe with new seeds. It starts from stage 40's
# averaged file, which is not shipped: the rule below asks this stage to improve on that start too.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights):
#   candidates  1 = the shipped file as it is (its figures: stage 40's rule, score 19.164 (19.16386)),
#               H = the mean of the start and the checkpoint of step 300 (half of train.steps):
#                   lightstereo export-weights runs/s_denoised/c3.safetensors OUT/checkpoints/step_0000300.ckpt
#                   OUT/cH.safetensors --half --precise-bn 50,
#               E = the mean of the start and the last step, exported the same way from last.ckpt;
#   sets        stage 40's thirteen, as `predict` runs them (`--refine lr --denoise auto`);
#   score       the mean of the thirteen; lowest wins. H or E replaces candidate 1 only if its score is at
#               least 0.3 point below candidate 1's and below the start's (18.864: stage 40's mean, 18.86419),
#               and no set is more than 1.0 point above candidate 1's (Motorcycle: 0.5). Cones is used for
#               no choice.
#   half-way    H is scored when step 300 is written (training paused meanwhile). The run goes on only if
#               H's score is at least 0.1 point below the start's (18.764 or lower). Otherwise it stops
#               there and H is the stage's only candidate.
#               (Written when it was scored: H, step 300: 18.690 (16.90, 10.06, 8.72, 16.14, 4.49, 48.84;
#               22.98, 12.63; 25.25, 5.88, 31.10, 26.32; 13.66), 0.174 below the start; the run went on.)
#   outcome     (written after the scores) 1: 19.164, H: 18.690 (18.68964), E: 18.833 (18.83336); H is
#               0.474 below candidate 1 and 0.174 below the start, no set more than 0.14 above candidate 1's
#               (Motorcycle 9.05 -> 8.72): H, the mean of stage 40's mean and step 300, is shipped.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 410, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 411, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 412, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 413, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 414, num_objects: [40, 90],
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
  seed: 410
  device: cpu
  threads: 2
  log_every: 10
  val_every: 100000
  ckpt_every: 50
  keep_checkpoints: 20
