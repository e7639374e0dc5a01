# Ablation row (paper Table 1) on synthetic driving data, same budget for all three rows.
# BL+Dep: depth-uniform planes, depth supervision, fixed SU (no GU)
model:
  preset: fast
  plane_sampling: depth
  refinement: fixed-su
  supervision: depth
data:
  cache_dir: out/cache/synthetic_drivingstereo_half
  train_count: 1200
  val_first_seed: 1000000
  val_count: 12
  crop: [256, 512]
schedule:
  phases: [20, 5, 15]
  steps_per_epoch: 50            # 40 epochs x 50 steps x batch 2: ~18 min each on 2 cores
  batch_size: 2
optimizer:
  name: adam
  lr: 0.001
run:
  seed: 0
  threads: 2
  max_minutes: 30
  val_every_epochs: 5
