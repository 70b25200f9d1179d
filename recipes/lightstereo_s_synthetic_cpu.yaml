# LightStereo-S from scratch on the procedural synthetic dataset, sized for a 2-core CPU box.
#
#   lightstereo train --config recipes/lightstereo_s_synthetic_cpu.yaml --out runs/s_synthetic_cpu
#   (stop any time with Ctrl-C / SIGTERM: it checkpoints; continue with --resume auto)
#
# Pairs are rendered on the fly (sample i is a pure function of (seed, i)), slightly larger than the crop
# so the crop position varies; rendering runs in one DataLoader worker so the main process keeps a core.
# Validation uses 16 pairs from a disjoint seed.
#
# The shipped `synthetic` weights were not one run of this file as written: they were trained in
# warm-started stages with overrides of it (scene size, seed, clutter, lr, steps). The exact commands
# are in docs/model_card.md.
#
# Speed, measured on the 2-core AMD EPYC box this recipe was written on (avx512_bf16, no AMX), while
# other jobs shared it (load 3-6), so read these as rough:
#   - one training step of LightStereo-S, batch 2, 256 x 512, 1 thread, synthetic tensors (interleaved
#     runs, median of 3): fp32 3.4 s, bf16 autocast 2.4 s  ->  bf16 is ~30 % faster there
#     (the loss is computed in fp32; use --precision fp32 for bit-exact comparisons);
#   - on a 2-core AVX2-only AMD EPYC (Zen 1, no bf16 units) the full-run shape below took 22 s per step in
#     bf16 against 6.2 s in fp32 (first 10 steps of each), hence `precision: auto`;
#   - rendering one 288 x 576 synthetic pair: 0.25-0.75 s on one core;
#   - a full run with this recipe's shape (bf16, batch 4, crop 256 x 448, 2 threads + 1 worker) logged
#     1.2-1.5 samples/s (about 0.3-0.37 steps/s) when the box was quiet and 0.3-0.5 while tests ran beside
#     it: 20000 steps take roughly 15-20 hours; stop and resume at will.
model:
  name: lightstereo_s
  max_disp: 192
  weights: null
  pretrained_backbone: false
data:
  train:
    name: synthetic
    options: {num_samples: 200000, height: 288, width: 576, max_disp: 192, seed: 0}
  val:
    name: synthetic
    options: {num_samples: 16, height: 256, width: 512, max_disp: 192, seed: 1000003}
    max_samples: 16
  num_workers: 1
  augment:
    crop: [256, 512]
    color_jitter: {brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05, gamma: [0.8, 1.2], asymmetric_prob: 0.2}
    erase: {prob: 0.3, max_patches: 2, size_range: [20, 60]}
    scale: false
    vertical_jitter: false
train:
  batch_size: 4
  steps: 20000
  # From scratch on small batches: the paper's rule (1e-4 x batch) would give 4e-4; a from-scratch run
  # tolerates and profits from a larger peak with the 1 % warm-up of OneCycle.
  lr: 1.0e-3
  weight_decay: 1.0e-5
  pct_start: 0.01
  grad_clip: 0.1
  precision: auto  # bf16 on CPUs with AVX512_BF16 / AMX, fp32 elsewhere (emulated bf16 is far slower)
  seed: 0
  device: cpu
  log_every: 10
  val_every: 500
  ckpt_every: 250
  keep_checkpoints: 3
