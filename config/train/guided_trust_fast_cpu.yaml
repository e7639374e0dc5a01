# Guided DDL-Net, stage 2a: the trust head (ddl_core.model.trust) joins, trained with the rest
# (run with the BCE target of commit a7496f7, "the hint is at least as near as the network"; the
# current target is stage 2b's, config/train/guided_trust2_fast_cpu.yaml).
# Stage 1 was config/train/guided_fast_cpu.yaml from the shipped unguided checkpoint, stopped
# after 15 epochs (1500 steps, 23 CPU min; its weights and log: train_state/guided_fast_cpu_stage1*).
# Same data and hints as stage 1; the BCE of the trust (is the hint nearer the truth than the
# network?) and the L1 of the trust-weighted mix join the losses. Photos:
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
  sgbm_full_resolution: 0.5
loss:
  uncertainty_weight: 0.1
  unknown_weight: 0.2
  trust_weight: 0.5
schedule:
  phases: [0, 0, 55]
  steps_per_epoch: 100
  batch_size: 2
optimizer:
  name: adam
  lr: 0.0001
  cosine_t_max: 55
  eta_min: 1.0e-6
run:
  seed: 4
  device: cpu
  threads: 1
  max_minutes: 78
  val_every_epochs: 5
  log_every_steps: 20
  init_checkpoint: train_state/guided_fast_cpu_stage1.pt
