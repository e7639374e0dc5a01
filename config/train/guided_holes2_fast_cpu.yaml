# Guided DDL-Net, stage 4 (stopped after epoch 45, not shipped: no better than stage 3 on the
# selection scenes, docs/history.md; log train_state/guided_holes2_fast_cpu_log.csv): stage 3 (config/train/guided_holes_fast_cpu.yaml)
# continued from the shipped weights with its hints banded as the estimator now makes them, a
# heavier hole loss (3) and a longer schedule (90 epochs at lr 5e-5), 45 minutes per session,
# resumed across sessions (epochs 1-24 with one-phase hints, 25-45 with the estimator's
# two-phase hints). Rerun from the start: ddl-train --config config/train/guided_holes2_fast_cpu.yaml
# Judge it as stage 3 was (docs/benchmarks.md: bench.guided on the selection scenes, bench.error_sources
# on the road scenes and the Motorcycle pair) before shipping it.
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
  hole_weight: 3.0                # (metres: depth supervision)
schedule:
  phases: [0, 0, 90]
  steps_per_epoch: 100
  batch_size: 2
optimizer:
  name: adam
  lr: 0.00005
  cosine_t_max: 90
  eta_min: 1.0e-6
run:
  seed: 8
  device: cpu
  threads: 1
  max_minutes: 45
  val_every_epochs: 4
  log_every_steps: 20
  init_checkpoint: ddl_core/weights/ddlnet_fast.pt
