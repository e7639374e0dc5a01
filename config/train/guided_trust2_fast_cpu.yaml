# Guided DDL-Net, stage 2b. Stage 2a (config/train/guided_trust_fast_cpu.yaml, 11 epochs, 1100
# steps, 24 CPU min; weights and log: train_state/guided_trust_stage2a*) trained the trust head
# with the target "the hint is at least as near the truth as the network"; on real pairs that
# head dropped good sub-pixel matches (docs/benchmarks.md). From its weights, the target is now
# "the hint is within 1 px of the truth, or as near as the network", each pixel's BCE weighted by
# how much the choice matters (ddl_core.losses.hint_trust_losses). Data and hints as before.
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
  sgbm_full_resolution: 0.5
loss:
  uncertainty_weight: 0.1
  unknown_weight: 0.2
  trust_weight: 0.5
schedule:
  phases: [0, 0, 35]
  steps_per_epoch: 100
  batch_size: 2
optimizer:
  name: adam
  lr: 0.0001
  cosine_t_max: 35
  eta_min: 1.0e-6
run:
  seed: 6
  device: cpu
  threads: 1
  max_minutes: 48
  val_every_epochs: 4
  log_every_steps: 20
  init_checkpoint: train_state/guided_trust_stage2a.pt
