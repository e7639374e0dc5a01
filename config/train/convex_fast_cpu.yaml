# Sharp depth edges: the shipped `fast` checkpoint (hazard_fast_cpu.yaml's result) fine-tuned with
# a learned convex upsampler (model.upsampling: convex, ddl_core/model/upsampling.py) in place of
# bilinear upsampling from the refinement's 1/4 resolution. Most of the error on real images and at
# range sits on depth edges, where bilinear upsampling blends fore- and background into a ramp.
# The upsampler starts as bilinear (zero weights, bilinear bias), so the run starts from the
# shipped output. Data and losses as in hazard_fast_cpu.yaml. Photos:
#   apt-get install plasma-workspace-wallpapers     # -> /usr/share/wallpapers
model:
  preset: fast
  feature_normalisation: l2
  upsampling: convex
data:
  cache_dir: out/cache/synthetic_drivingstereo_half
  camera: drivingstereo_half
  train_first_seed: 0
  train_count: 1200
  photo_dir: /usr/share/wallpapers
  photo_street_count: 600
  hazard_street_count: 600
  object_count: 900
  val_first_seed: 1000000
  val_count: 12
  crop: [256, 512]
  render_workers: 2
  augmentation: strong
loss:
  uncertainty_weight: 0.1
  unknown_weight: 0.2
schedule:
  phases: [0, 0, 38]
  steps_per_epoch: 150
  batch_size: 2
optimizer:
  name: adam
  lr: 0.0001
  cosine_t_max: 38
  eta_min: 1.0e-6
run:
  seed: 3
  device: cpu
  threads: 1
  max_minutes: 95
  val_every_epochs: 3
  log_every_steps: 20
  init_checkpoint: ddl_core/weights/ddlnet_fast.pt
