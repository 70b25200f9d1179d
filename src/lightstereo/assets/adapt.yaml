# lightstereo adapt: the network fine-tuned on the default pipeline's confident answers on one camera's
# pairs (docs/camera.md, "Adapt the network to your camera"). The command fills in what depends on the
# pairs: the camera entry's root (its work folder) and held-out share, the crop (at most the frames'
# size, in multiples of 32), the synthetic entry's size (at least the crop), model.weights
# (--weights), train.steps (--steps) and train.device (--device); --set KEY=VALUE changes anything
# else, as in `train`.
#
#   lightstereo adapt 'rec/left/*.png' 'rec/right/*.png' -o adapted.safetensors
#   lightstereo adapt recording.mp4 --sbs --calib stereo.yaml -o adapted.safetensors --every 10
#
# Small data and labels with holes: trained weights to start from, a peak learning rate of 2e-4 over
# 3000 steps (the command then writes two thirds of the fine-tuned weights and one third of those it
# started from, --blend: research/lineage.md, "Adapting to a camera"), batch 2
# with the norm layers' statistics frozen (re-estimated from batches of 2 they would cost more than the
# learning gains: docs/training.md, "Fine-tuning"), the paper's augmentations (colour jitter, random
# erase, random scale with nearest-neighbour labels, random crop), and a fifth of every batch drawn
# from the synthetic scenes the shipped weights were trained on, with exact ground truth, so that what
# the network knew is kept. Pixels the labels leave at 0 are not supervised.
model:
  name: lightstereo_s
  max_disp: 192
  weights: synthetic
  pretrained_backbone: false
data:
  train:
    - {name: folder, label: camera, root: null, split: train, options: {val_fraction: 0.1}, weight: 0.8}
    - name: synthetic
      label: synthetic
      # The scene families mixed as in the shipped weights' stage 22 (lightstereo_s_synthetic_mixed.yaml),
      # at the size and range that stage rendered (a seed no validation set of the package draws): rendered
      # at the crop's size instead, with the range scaled down with it, the large disparities were never
      # rehearsed and adapting cost the card's other sets up to 3 points (docs/camera.md, section 5).
      options: {num_samples: 100000, height: 288, width: 512, max_disp: 128, seed: 6300000,
                layout: {default: 0.4, driving: 0.35, room: 0.25}}
      weight: 0.2
  val: null       # the command scores the held-out pairs itself, before and after
  num_workers: 1
  augment:
    crop: [320, 640]
    color_jitter: {brightness: 0.4, contrast: 0.4, saturation: 0.4, hue: 0.159, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.5, max_patches: 2, size_range: [50, 100]}
    scale: {min_log2: -0.2, max_log2: 0.4, stretch: 0.2, prob: 1.0, disp_mode: nearest}
    vertical_jitter: false
train:
  batch_size: 2
  freeze_bn: true
  steps: 3000
  epochs: null
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.05
  grad_clip: 0.1
  precision: auto
  seed: 0
  device: auto
  log_every: 20
  ckpt_every: 100
  keep_checkpoints: 2
  tensorboard: false
