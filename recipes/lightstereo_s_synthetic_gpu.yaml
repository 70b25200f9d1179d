# LightStereo-S, a GPU stage for a lent ~15-minute GPU slot: stage 41's data (the shipped file's), fine-tuned
# from the shipped `synthetic` weights with four times stage 41's batch, for as many samples as the slot
# renders. Run it with scripts/gpu_train.sh, which says how to carry the textures; on any CUDA machine:
#
#   make the texture folder as research/recipes/lightstereo_s_synthetic_photos.yaml's header shows
#   (data/textures_0ad; for the lent machine at --quality 65, so that the tree that travels stays under
#   64 MiB), then
#   lightstereo train --config recipes/lightstereo_s_synthetic_gpu.yaml --out runs/s_gpu
#   (`synthetic` names the shipped file: once another is shipped, give --set model.weights= stage 41's.)
#
# Why this data and this size: five CPU stages from the shipped file (42-46, 300-600 steps of batch 4,
# 1,200-2,400 crops each) changed the data and none moved the thirteen-set score by 0.3 point; stage 41,
# the last that did, trained on this mix. Clutter (bad-3 49 %, EPE 11.6 px) and the noisy sets carry the
# score, and stage 31's extra clutter did not move clutter in 362 steps: the CPU stages see too few crops
# for a change of mix to show. On the GPU machine the rendering is the limit: one crop of this mix takes
# 0.72 s on one core of a 2-core AMD EPYC (camera effects, JPEG and `predict`'s noise gates included), so
# 14 rendering processes give about 20-30 crops per second, 8,000-11,000 in the 6.5 minutes of training
# that a 600 s call leaves besides start-up and export: 4-5 CPU stages' worth. 600 steps of batch 16
# (9,600 crops) at a 2e-4 peak (stage 41's 1e-4 at batch 4, times the square root of the batch's growth);
# new seeds. When max_minutes stops the run before step 600, its last checkpoint is taken as it is.
#
# Choosing the file to ship (the rule, fixed before any figure of the new weights; scored on a CPU after
# the slot, on the files scripts/gpu_train.sh exports on the GPU machine and brings back):
#   candidates  1 = the shipped file as it is (stage 41's; its figures: stage 41's rule, score 18.690
#                   (18.68964)),
#               L = the last step (600, or the last checkpoint when max_minutes stops the run first):
#                   lightstereo export-weights RUN/checkpoints/last.ckpt cL.safetensors --half --precise-bn 13
#                   (13 batches of 16: the 208 crops that 50 batches of 4 are in the CPU stages' rules),
#               M = the mean of 1 and the last step: lightstereo export-weights START RUN/checkpoints/last.ckpt
#                   cM.safetensors --half --precise-bn 13,
#               H = the mean of 1 and step 300, exported as M from RUN/checkpoints/step_0000300.ckpt (none
#                   if the run stops before step 300);
#   sets        stage 41's thirteen, as `predict` runs them (`--refine lr --denoise auto`):
#               research/scripts/score_synthetic_families.py --weights FILE --refine lr --denoise auto --sets room_32,
#                   room_vga,motorcycle,driving_full,driving_kitti_24,clutter_18,room_vga_dy1,
#                   driving_kitti_24_dy1,room_vga_n2,driving_kitti_24_n2,room_vga_n2_jpeg85,
#                   room_vga_n1_jpeg85,room_vga_jpeg85
#   score       the mean of the thirteen; lowest wins. L, M or H replaces candidate 1 only if its score is
#               at least 0.3 point below candidate 1's (18.389 or lower) and no set is more than 1.0 point
#               above candidate 1's (Motorcycle: 0.5); when several do, the lowest score. Cones is used
#               for no choice.
#   outcome     (written after the scores)
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 288, width: 512, max_disp: 128, seed: 470, num_objects: [10, 45],
                far_background: 0.5, layout: {default: 0.25, driving: 0.15, room: 0.6},
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 480, width: 640, max_disp: 128, seed: 471, layout: room,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.25
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 472, layout: driving,
                road_disp: [50, 110], photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.10
      options: {num_samples: 200000, height: 375, width: 1242, max_disp: 192, seed: 473, layout: driving,
                photo_dir: data/textures_0ad, photo_share: 0.5}
    - name: synthetic
      weight: 0.15
      options: {num_samples: 200000, height: 352, width: 640, max_disp: 192, seed: 474, num_objects: [40, 90],
                far_background: 0.2, photo_dir: data/textures_0ad, photo_share: 0.5}
  epoch_size: 20000
  val: null
  num_workers: 14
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
  batch_size: 16
  steps: 600
  max_minutes: 6.5
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: bf16
  seed: 470
  device: cuda
  threads: 2
  log_every: 25
  val_every: 100000
  ckpt_every: 100
  keep_checkpoints: 10
