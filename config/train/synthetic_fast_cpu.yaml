# The shipped checkpoint: `fast` preset on rendered DrivingStereo-like scenes, on a 2-core CPU.
# Paper's structure (3 phases, L1 on both stages, cosine annealing T_max 5 / eta_min 4e-8, 256x512
# crops); Adam instead of momentum SGD because the CPU budget is ~1 hour, not ~40 GPU epochs.
# 40 epochs x 150 steps x batch 2 on 1200 rendered scenes: about 60 min on 2 cores.
model:
  preset: fast
data:
  cache_dir: out/cache/synthetic_drivingstereo_half
  camera: drivingstereo_half
  train_first_seed: 0
  train_count: 1200
  val_first_seed: 1000000
  val_count: 12
  crop: [256, 512]
  render_workers: 2
schedule:
  phases: [20, 5, 15]      # the paper's DrivingStereo split
  steps_per_epoch: 150
  batch_size: 2
optimizer:
  name: adam
  lr: 0.001
  cosine_t_max: 5
  eta_min: 4.0e-8
run:
  seed: 0
  device: cpu
  threads: 2
  max_minutes: 80
  val_every_epochs: 5
  log_every_steps: 20
