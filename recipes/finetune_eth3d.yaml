# Fine-tune on ETH3D two-view (27 grey training scenes, small disparities):
#
#   lightstereo check-data --dataset eth3d --root data/ETH3D
#   lightstereo train --config recipes/finetune_eth3d.yaml --root data/ETH3D --out runs/s_eth3d
#
# Small data: trained weights to start from, a low peak lr (5e-5), 2,000 steps of batch 2, and the
# paper's augmentations. The images are about 940 x 490, so the crop is 384 x 704 (multiples of 32) and
# random scale stays near 1 (2^[-0.2, 0.4]); the disparities are far below max_disp. Colour jitter is
# mild: the views are grey, so hue and saturation do nothing.
#
# Validation is off: ETH3D's 20 test scenes have no public ground truth. To hold scenes out, give the
# train entry options.file_list ("two_view_training/<scene>/im0.png two_view_training/<scene>/im1.png
# two_view_training_gt/<scene>/disp0GT.pfm" lines) and a val entry (name eth3d, split train) with the
# other scenes' list; or score on Middlebury (lightstereo eval --dataset middlebury2014).
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic         # or sceneflow-s (the authors' SceneFlow weights, a download)
  pretrained_backbone: false
data:
  train: {name: eth3d, root: data/ETH3D, split: train}
  val: null
  num_workers: 2
  augment:
    crop: [384, 704]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.0, hue: 0.0, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.5, max_patches: 2, size_range: [50, 100]}
    scale: {min_log2: -0.2, max_log2: 0.4, stretch: 0.2, prob: 1.0, disp_mode: nearest}
    vertical_jitter: false
train:
  batch_size: 2
  freeze_bn: true           # norm layers in eval mode: running statistics as loaded, not re-estimated
                            # from batches of 2 (docs/training.md, "Fine-tuning")
  steps: 2000
  epochs: null
  lr: 5.0e-5
  weight_decay: 1.0e-5
  pct_start: 0.01
  grad_clip: 0.1
  precision: auto
  seed: 0
  device: auto
  log_every: 20
  val_every: 500
  ckpt_every: 250
  keep_checkpoints: 3
