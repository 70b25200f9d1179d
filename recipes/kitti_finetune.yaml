# KITTI fine-tuning, the paper's recipe (Sec. IV-A): start from a SceneFlow model, train on KITTI 2012 +
# KITTI 2015 training pairs mixed, 500 epochs, batch 2, OneCycleLR with max lr 2e-4.
#
#   lightstereo train --config recipes/kitti_finetune.yaml --out runs/s_kitti \
#       --set model.weights=runs/s_sceneflow/model.safetensors \
#       --set data.train.0.root=/data/kitti2012 ...   (or edit the roots below)
#
# model.weights accepts a file from this project (model.safetensors, best.ckpt) or the authors' SceneFlow
# checkpoint by tag (sceneflow-s, sceneflow-m, ...). Change model.name with it for the M/L/H variants.
# KITTI has no public ground truth for its test split, so validation is off; to hold out pairs, give both
# datasets options.file_list (lines "left right disp", relative to the root) and add a val entry.
model:
  name: lightstereo_s
  max_disp: 192
  weights: sceneflow-s
  pretrained_backbone: false   # the SceneFlow weights already hold the trunk
data:
  train:
    - {name: kitti2012, root: data/kitti2012, split: train}
    - {name: kitti2015, root: data/kitti2015, split: train}
  val: null
  num_workers: 4
  augment:
    crop: [320, 736]
    color_jitter: false
    erase: false
    scale: false
    vertical_jitter: false
train:
  batch_size: 2
  freeze_bn: true           # norm layers in eval mode (the paper's run re-estimated the statistics):
                            # statistics as loaded, not from batches of 2 (docs/training.md, "Fine-tuning")
  epochs: 500
  steps: null
  lr: 2.0e-4
  weight_decay: 1.0e-5
  pct_start: 0.01
  grad_clip: 0.1
  precision: fp32
  seed: 0
  device: auto
  log_every: 50
  val_every: 5000
  ckpt_every: 5000
  keep_checkpoints: 3
