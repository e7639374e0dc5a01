# As transfer_fast_cpu.yaml, plus parameter-free L2 feature normalisation before matching (the
# ablation row for that lever).
# Domain-randomised fine-tuning of the shipped `fast` checkpoint (issue: accuracy on data we did
# not render). Beside the 1200 procedural streets: 600 streets with photo textures and 900
# FlyingThings-style object scenes, each with its own random camera (f*B 50-1000 px*m, cx offsets)
# and depth range; per-view photometric augmentation. Photos: a folder of JPEG/PNG, here Debian's
#   apt-get install plasma-workspace-wallpapers     # -> /usr/share/wallpapers
# (bench/accuracy.py scores road scenes textured from another package's photos).
model:
  preset: fast
  feature_normalisation: l2
data:
  cache_dir: out/cache/synthetic_drivingstereo_half
  camera: drivingstereo_half
  train_first_seed: 0
  train_count: 1200
  photo_dir: /usr/share/wallpapers
  photo_street_count: 600
  object_count: 900
  val_first_seed: 1000000
  val_count: 12
  crop: [256, 512]
  render_workers: 2
  augmentation: strong
schedule:
  phases: [0, 0, 40]       # fine-tuning a 3-phase-trained network: all layers train
  steps_per_epoch: 150
  batch_size: 2
optimizer:
  name: adam
  lr: 0.0002
  cosine_t_max: 40
  eta_min: 1.0e-6
run:
  seed: 1
  device: cpu
  threads: 1
  max_minutes: 105
  val_every_epochs: 2
  log_every_steps: 20
  init_checkpoint: ddl_core/weights/ddlnet_fast.pt
