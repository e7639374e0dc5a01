# Ablation row beside the paper's Table 1: DDL-Net (the ddlnet row) with depth hints in its planes
# and AGDR (guidance: hints), trained from scratch with the same data, budget and seeds as the
# other rows. Each crop gets SGBM hints made on it as the estimator makes them (70 %: half size,
# or full size for 30 % of those), LiDAR-like scan lines from the ground truth (15 %), or none.
model:
  preset: fast
  plane_sampling: depth
  refinement: gu
  supervision: depth
  guidance: hints
data:
  cache_dir: out/cache/synthetic_drivingstereo_half
  train_count: 1200
  val_first_seed: 1000000
  val_count: 12
  crop: [256, 512]
hints:
  sgbm: 0.7
  lidar: 0.15
  sgbm_full_resolution: 0.3
schedule:
  phases: [20, 5, 15]
  steps_per_epoch: 50            # 40 epochs x 50 steps x batch 2, as the other rows
  batch_size: 2
optimizer:
  name: adam
  lr: 0.001
run:
  seed: 0
  threads: 2
  max_minutes: 30
  val_every_epochs: 5
