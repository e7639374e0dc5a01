# ddl-adapt / live adaptation: loss weights and optimiser (ddl_core.adaptation.AdaptConfig).
#   ddl-adapt --bag my_bag --config config/adapt.yaml --out out/adapted.pt --minutes 10
proxy_weight: 1.0          # L1 in depth against OpenCV SGBM's confident pixels (LR-checked, unique, textured)
photometric_weight: 0.0    # SSIM + L1 of the right image warped by the predicted depth (occlusions masked)
smoothness_weight: 0.0     # edge-aware smoothness of inverse depth
lr: 0.0002                 # Adam
crop: [256, 512]           # height, width of each step's random crop
min_depth: 1.0             # the cost volume's range: set it to your scene's
max_depth: 80.0
num_planes: 0              # 0 = the checkpoint's
divergence_factor: 5.0     # a step with loss > this x the running mean is undone (last good weights)
hint_dropout: 0.5          # a guided network's hints withheld on this share of each crop (32 px squares)
anchor_weight: 1.0          # L1 to the starting network's depth where SGBM gives no label (keeps what adaptation cannot check)
