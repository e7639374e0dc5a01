# Guided DDL-Net (README "Guided DDL-Net"): the shipped `fast` checkpoint fine-tuned to take depth
# hints into its planes and AGDR. Each crop gets SGBM hints made on it exactly as the estimator
# makes them (70 %: half size, or full size for 30 % of those), LiDAR-like scan lines sampled
# from the ground truth (15 %), or none (15 %, so the same weights run without hints). Hint layers
# start at zero, so step 0 is the shipped network. Photos:
#   apt-get install plasma-workspace-wallpapers     # -> /usr/share/wallpapers
model:
  preset: fast
  feature_normalisation: l2
  guidance: hints
data:
  cache_dir: out/cache/synthetic_drivingstereo_half
  camera: drivingstereo_half
  train_first_seed: 0
  train_count: 300
  photo_dir: /usr/share/wallpapers
  photo_street_count: 200
  hazard_street_count: 200
  object_count: 300
  val_first_seed: 1000000
  val_count: 12
  crop: [256, 512]
  render_workers: 1
  augmentation: strong
hints:
  sgbm: 0.7
  lidar: 0.15
  sgbm_full_resolution: 0.3
loss:
  uncertainty_weight: 0.1
  unknown_weight: 0.2
schedule:
  phases: [0, 0, 90]
  steps_per_epoch: 100
  batch_size: 2
optimizer:
  name: adam
  lr: 0.0001
  cosine_t_max: 90
  eta_min: 1.0e-6
run:
  seed: 3
  device: cpu
  threads: 1
  max_minutes: 120
  val_every_epochs: 4
  log_every_steps: 20
  init_checkpoint: ddl_core/weights/ddlnet_fast_unguided.pt
