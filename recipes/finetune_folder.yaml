# Fine-tune a model on your own rectified pairs (lightstereo.data.StereoFolder; README "Train and evaluate on
# your own data" draws the folder layout):
#
#   lightstereo check-data --dataset folder --root data/my_pairs
#   lightstereo train --config recipes/finetune_folder.yaml --root data/my_pairs --out runs/my_pairs
#   lightstereo export-weights runs/my_pairs/checkpoints/best.ckpt my_pairs.safetensors
#
# Small-data defaults: start from trained weights (model.weights: a tag or a .safetensors/.ckpt file), a
# low peak learning rate (2e-5, a tenth of the paper's KITTI fine-tuning peak of 2e-4: few pairs overfit
# fast), a short schedule (2,000 steps of batch 2 = 4,000 crops; raise it with --steps for thousands of
# pairs), and the paper's generalisation augmentations (colour jitter, random erase, random scale, random
# crop), which matter most when the pairs are few. One pair in ten (evenly spaced by name, the same in
# every run) is held out as validation; checkpoints/best.ckpt is the lowest validation EPE.
#
# Depth instead of disparity (DIR/depth/): add the camera, e.g.
#   --set data.train.options.focal=721.5 --set data.train.options.baseline=0.54 (and the same for data.val),
# or put a Middlebury/KITTI calib.txt in DIR. 16-bit PNG disparity with another scale than KITTI's 256:
#   options.disp_scale. Sparse ground truth (LiDAR) is safe: random scale resamples it nearest-neighbour.
# Crops larger than your images are padded with unscored pixels; for small images lower --crop (x32).
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic         # the weights shipped in the package (offline); or sceneflow-s (the authors', a
                             # download), or a model.safetensors / best.ckpt of an earlier run
  pretrained_backbone: false  # the weights above already hold the trunk
data:
  train:
    name: folder
    root: data/my_pairs
    split: train
    options: {val_fraction: 0.1}
  val:
    name: folder
    root: data/my_pairs
    split: val
    options: {val_fraction: 0.1}
    max_samples: 50
  num_workers: 2
  augment:
    crop: [320, 736]
    color_jitter: {brightness: 0.4, contrast: 0.4, saturation: 0.4, hue: 0.159, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.5, max_patches: 2, size_range: [50, 100]}
    scale: {min_log2: -0.2, max_log2: 0.4, stretch: 0.2, prob: 1.0, disp_mode: nearest}
    vertical_jitter: false
train:
  batch_size: 2
  freeze_bn: true           # norm layers in eval mode: running statistics as loaded, not re-estimated
                            # from batches of 2 (docs/training.md, "Fine-tuning")
  steps: 2000
  epochs: null
  lr: 2.0e-5
  weight_decay: 1.0e-5
  pct_start: 0.01
  grad_clip: 0.1
  precision: auto
  seed: 0
  device: auto
  log_every: 20
  val_every: 200
  ckpt_every: 200
  keep_checkpoints: 3
