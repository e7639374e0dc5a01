# Guided DDL-Net, stage 3: completion. With every hint kept (the node's default), the published
# depth is the network's own only where no hint is: SGBM's holes (occlusions, the left border,
# plain surfaces). From stage 2b's weights (the guided checkpoint of release 0.2.0:
#   git show e286e3d:ddl_core/weights/ddlnet_fast.pt > out/ddlnet_fast_stage2b.pt
# ), an extra L1 there
# (`loss.hole_weight`, ddl_core.losses.hole_loss), the trust head also taught to distrust hints
# on the sky (SGBM's phantoms), and SGBM hints mostly at full size (the default). Hints are made
# as the estimator makes them, robust smoothing included (the first run of this config predates the
# banded SGBM hints, which differ only nearer than fB/128: 4.3 m on the DrivingStereo camera).
# Its epoch 44 is the shipped ddlnet_fast.pt.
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
  sgbm: 0.75
  lidar: 0.1
  sgbm_full_resolution: 0.8
loss:
  uncertainty_weight: 0.1
  unknown_weight: 0.2
  trust_weight: 0.5
  hole_weight: 2.0                # (metres: depth supervision)
schedule:
  phases: [0, 0, 46]
  steps_per_epoch: 100
  batch_size: 2
optimizer:
  name: adam
  lr: 0.0001
  cosine_t_max: 46
  eta_min: 1.0e-6
run:
  seed: 7
  device: cpu
  threads: 1
  max_minutes: 100
  val_every_epochs: 4
  log_every_steps: 20
  init_checkpoint: out/ddlnet_fast_stage2b.pt
