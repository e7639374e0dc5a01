# Fine-tuning of the shipped `fast` checkpoint (transfer_fast_l2_cpu.yaml's result) towards what
# stereo finds hard (issues: accuracy on data we did not render; no phantom obstacles). Beside the
# data of transfer_fast_l2_cpu.yaml: 600 `street_hazard` pairs (random skies: uniform, overcast,
# glare, night; a photo road repeating every 1.5-8 m; textureless and over-exposed boards), and the
# uncertainty terms: SU as a Laplace likelihood of the error, pushed to the range's span where there
# is no depth. Photos as before:
#   apt-get install plasma-workspace-wallpapers     # -> /usr/share/wallpapers
model:
  preset: fast
  feature_normalisation: l2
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
  phases: [0, 0, 55]
  steps_per_epoch: 150
  batch_size: 2
optimizer:
  name: adam
  lr: 0.0001
  cosine_t_max: 55
  eta_min: 1.0e-6
run:
  seed: 2
  device: cpu
  threads: 1
  max_minutes: 130
  val_every_epochs: 3
  log_every_steps: 20
  init_checkpoint: ddl_core/weights/ddlnet_fast.pt
