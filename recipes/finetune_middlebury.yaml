# Fine-tune on Middlebury: the MiddEval3 training scenes at half resolution mixed with the 2021 scenes.
#
#   lightstereo check-data --dataset middlebury2014 --root data/MiddEval3 --resolution H
#   lightstereo check-data --dataset middlebury2014 --root data/Middlebury2021/data
#   lightstereo train --config recipes/finetune_middlebury.yaml --out runs/s_middlebury \
#       --set data.train.0.root=/data/MiddEval3 --set data.train.1.root=/data/Middlebury2021/data
#
# 15 + 24 scenes: small data, so trained weights to start from, a low peak lr (5e-5, a quarter of the
# paper's KITTI fine-tuning peak), 3,000 steps of batch 2, and the paper's augmentations. Each batch
# position draws MiddEval3 with probability 0.6 and the 2021 scenes with 0.4 (lightstereo.data.mixing:
# weights, not the sets' sizes, decide; log.jsonl counts the samples taken from each). Without the 2021
# download, delete its entry. The 2021 scenes are stored at full size (1920 x 1080), so their
# disparities run past max_disp more often than MiddEval3's half-size ones; random scale down to half
# size brings more of them in range, and pixels with gt >= max_disp are not supervised.
#
# Validation is off: every public Middlebury scene with ground truth is in the training mix above, and
# MiddEval3's test scenes have none. To keep scenes out, give an entry options.file_list
# ("im0 im1 disp0GT" lines relative to its root) and add a val entry with the held-out list, or score
# the result on ETH3D (lightstereo eval --dataset eth3d).
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic         # or sceneflow-s (the authors' SceneFlow weights, a download)
  pretrained_backbone: false
data:
  train:
    - {name: middlebury2014, root: data/MiddEval3, split: train, options: {resolution: H}, weight: 0.6}
    - {name: middlebury2014, root: data/Middlebury2021/data, split: train, weight: 0.4}
  val: null
  num_workers: 2
  augment:
    crop: [320, 736]
    color_jitter: {brightness: 0.4, contrast: 0.4, saturation: 0.4, hue: 0.159, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.5, max_patches: 2, size_range: [50, 100]}
    scale: {min_log2: -1.0, max_log2: 0.2, stretch: 0.2, prob: 1.0, disp_mode: nearest}
    vertical_jitter: false
train:
  batch_size: 2
  freeze_bn: true           # norm layers in eval mode: running statistics as loaded, not re-estimated
                            # from batches of 2 (docs/training.md, "Fine-tuning")
  steps: 3000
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
