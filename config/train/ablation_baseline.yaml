# Ablation row (paper Table 1) on synthetic driving data, same budget for all three rows.
# Baseline: disparity-uniform planes, disparity supervision, fixed-step refinement
model:
  preset: fast
  plane_sampling: disparity
  refinement: fixed-su
  supervision: disparity
  fixed_scale_uncertainty: 1.0   # px: the Baseline refines in disparity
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
