"""A training step from a channels-last batch neither crashes (PyTorch 2.13 oneDNN) nor differs.

Run in a subprocess: the failure this guards against is a double free or a segfault, which would
take pytest down with it.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

STEP = textwrap.dedent('''
    import torch
    from ddl_core.config import preset
    from ddl_core.data.datasets import network_batch
    from ddl_core.model import DDLNet
    torch.set_num_threads(1)
    torch.manual_seed(0)
    # What stacking HWC arrays and permuting gives: channels-last memory.
    left = torch.rand(2, 128, 256, 3).permute(0, 3, 1, 2)
    right = torch.rand(2, 128, 256, 3).permute(0, 3, 1, 2)
    assert left.is_contiguous(memory_format=torch.channels_last)
    grads = []
    for batch in (network_batch({'left': left, 'right': right}),
                  {'left': left.contiguous(), 'right': right.contiguous()}):
        assert batch['left'].is_contiguous() and batch['right'].is_contiguous()
        torch.manual_seed(1)
        net = DDLNet(preset('fast').replace(num_planes=8)).train()
        for _ in range(2):
            net.zero_grad()
            out = net(batch['left'], batch['right'], torch.full((2,), 100.0), torch.zeros(2))
            (out.depth.mean() + out.coarse_depth.mean()).backward()
        grads.append(torch.cat([p.grad.flatten() for p in net.parameters() if p.grad is not None]))
    assert torch.equal(grads[0], grads[1]), 'gradients differ'
    print('ok')
''')


def test_one_backward_step_from_a_channels_last_batch() -> None:
    done = subprocess.run([sys.executable, '-c', STEP], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f'exit {done.returncode}: {done.stderr[-2000:]}'
    assert done.stdout.strip() == 'ok'
