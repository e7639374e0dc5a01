# Parameters of ddl_ros stereo_depth_node. Every parameter is listed with its default.
# ros2 run ddl_ros stereo_depth_node --ros-args --params-file <share>/ddl_ros/config/stereo_depth.yaml
/**:                          # any node name and namespace (ros2 run ... -r __ns:=/cam1)
  ros__parameters:
    # Model (read-only: restart to change)
    checkpoint: ""              # DDL-Net checkpoint path; "" = the shipped ddl_core/weights/ddlnet_fast.pt
    onnx_model: ""              # exported model (ddl-export) to run with onnxruntime instead; "" = PyTorch
    device: cpu                 # torch device: cpu, cuda, cuda:1 ...
    num_threads: 0              # CPU threads (torch, OpenCV); 0 = measured, again when frame times jump
    memory_format: auto         # channels_last, contiguous (NCHW) or auto: measured on the first 6 sets
    # Speed for accuracy (changeable at run time): fast, balanced or accurate. The mode sets
    # input_scale, guidance_phases and guidance_full_size_disparities; one of them given here
    # overrides its mode's value (docs/benchmarks.md, "Depth modes").
    depth_mode: balanced
    # input_scale: 0.5          # resize both images by this before the network (the mode's value)
    # Cost volume (changeable at run time; accuracy is best near the trained range)
    min_depth: 1.0              # metres, nearest plane
    max_depth: 80.0             # metres, farthest plane
    num_planes: 0               # depth planes; 0 = the checkpoint's (fast: 24)
    # Outputs (changeable at run time)
    output_resolution: input    # input: the camera's resolution (post-processing there too); network: after input_scale
    depth_encoding: 32FC1       # 32FC1 metres with NaN = no estimate (REP 118), or 16UC1 millimetres, 0 = none
    uncertainty_threshold: 0.0  # metres; depth whose scale uncertainty exceeds this becomes NaN; 0 = off
    # No depth where stereo cannot know (on by default; docs/history.md "No phantom obstacles"):
    min_texture: 0.15           # grey levels; no depth where the image has less horizontal detail (sky); 0 = off
    texture_margin: 5           # pixels around such plain regions that get no depth either
    texture_noise_ratio: 0.13   # raise min_texture to this x the frame's noise sigma where higher; 0 = off
    max_photometric_error: 0.0  # grey levels; no depth where the warped right image differs from the left; 0 = off
    subpixel_radius: 0          # px; 3: refine depth by matching at full resolution (more accurate at range, slower); 0 = off
    # Depth hints (changeable at run time; docs/training.md "Guided DDL-Net"):
    guidance: auto              # auto: sgbm for a guided checkpoint, else none; none; sgbm: OpenCV SGBM on the pair; topic: hints/depth or hints/points; sgbm+topic: both
    guidance_scale: 1.0         # size at which sgbm hints are matched (0.5: half size, faster, less precise)
    guidance_smoothing: 3.0     # robust smoothing of sgbm hints (px; 0 = off)
    # guidance_full_size_disparities: 64  # sgbm hints: disparities at full size, the nearer range at half (the mode's value)
    # guidance_phases: 2        # sgbm hints: n matches with the right image shifted by 1/n px averaged (the mode's value)
    hint_agreement: 1.0         # px; keep a hint's value where the network's disparity is this close; 0 = never
    hint_trust: 0.0             # a guided checkpoint keeps a hint's value where its trust exceeds this; 0 = every hint
    max_input_pixels: 4000000   # sets larger than this (after input_scale) are rejected before decoding
    classical_check: true       # sgbm hints: the network's depth where SGBM answered stays within its SU, else SGBM's
    occlusion_fill: true        # with hints: occlusion strips (left of a nearer object) take the background hint's depth
    hint_completion: true       # topic hints (a LiDAR's) carried along surfaces, fused with stereo by uncertainty
    hint_max_age_sec: 0.05      # a hint farther than this from its set's stamp is stale: not used, counted
    hint_wait_sec: 0.1          # a set waits this long for a hint not yet come (a LiDAR's sweep ends after the images)
    fill_holes: false           # true: dense depth, holes filled along rows (their uncertainty is +inf)
    # Depth over time (changeable at run time; docs/node.md "Depth over time"): none, static (a fixed
    # camera) or odometry (nav_msgs/Odometry on odom). Each set is fused with the last ones, moved by
    # the motion, by uncertainty; a moving object restarts its pixels' history; holes stay holes.
    temporal.mode: none
    temporal.max_frames: 10             # history strength: at most this many sets count (1 = the set alone)
    temporal.camera_pose: [0.0, 0.0, 0.0, -0.5, 0.5, -0.5, 0.5]   # left optical frame in odometry's child frame: x y z qx qy qz qw (write 0.0, not 0)
    temporal.camera_pose_from_tf: true  # where tf2_ros is importable (a system ROS): the camera's pose from TF, this one only where TF has none
    temporal.odom_max_age_sec: 0.1      # odometry farther than this from a set's stamp: single-frame, history restarts
    temporal.max_speed: 60.0            # m/s; a faster motion between two sets is an odometry jump: history restarts
    temporal.motion_stereo: false       # depth from motion: far depth matched against the last frames' left images (docs/node.md)
    temporal.time_offset_sec: 0.0       # the odometry's clock minus the camera's (s)
    point_cloud.use_color: true # packed rgb from the left image
    point_cloud.stride: 1       # keep every stride-th row and column
    point_cloud.max_depth: 0.0  # metres; farther points become NaN; 0 = max_depth
    # Live adaptation to this camera (read-only)
    adaptation.enabled: false           # adapt the network while running (SGBM proxy labels); not with onnx_model
    adaptation.every_n_sets: 10         # offer every n-th set to the adaptation thread
    adaptation.learning_rate: 0.0001    # Adam
    adaptation.crop_height: 192         # px, crop of each adaptation step
    adaptation.crop_width: 384
    adaptation.save_path: ""            # where adapted weights are saved (periodically, on shutdown); "" = not saved
    adaptation.save_period_sec: 60.0
    adaptation.validate_every: 20       # steps between validations on held-out labels (new weights only if better)
    # Synchronisation and input QoS (read-only)
    image_transport: raw        # raw: Image on left|right/image_rect; compressed: CompressedImage on .../compressed
    approximate_sync: false     # false: exact stamps; true: nearest within sync_tolerance_sec
    sync_tolerance_sec: 0.01
    queue_size: 5               # per topic, while waiting for a match
    # Input QoS: sensor data (best effort, keep last 5) unless overridden per topic, image_pipeline-style:
    # qos_overrides./left/image_rect.subscription.reliability: reliable   (also .depth, .history)
