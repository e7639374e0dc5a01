#!/usr/bin/env bash
# The paper's Table 1 on our synthetic driving data: Baseline, BL+Dep, DDL-Net, same budget each,
# evaluated on the same held-out rendered frames with OpenCV SGBM beside them.
#   bash bench/ablation.sh            (about 3 x 20 min on 2 CPU cores; far less on a GPU)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
for row in baseline bl_dep ddlnet; do
  "$PY" -m ddl_core.training.cli --config "config/train/ablation_${row}.yaml" --out "out/ablation/${row}"
done
"$PY" -m ddl_core.evaluation --kind synthetic --seeds 2000000:20 --out out/ablation/eval \
  --checkpoint out/ablation/baseline/best.pt out/ablation/bl_dep/best.pt out/ablation/ddlnet/best.pt
