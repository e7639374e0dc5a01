"""One-frame runs of the benchmark scripts behind the README's numbers: they run, and say what they measure.

Photos for the outside road scenes are made here (the scripts default to a Debian package that CI
does not install); the real Motorcycle pair needs scikit-image, so these runs leave it out.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from bench import (
    accuracy,
    adapt,
    bench_inference,
    bench_interleaved,
    depth_modes,
    error_sources,
    guided,
    lidar,
    matching_floor,
    outside_scenes,
    runtimes,
    safety,
    temporal,
)


@pytest.fixture(scope='module')
def photos(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp('photos')
    rng = np.random.default_rng(0)
    for index in range(3):
        noise = cv2.resize(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), (512, 384), interpolation=cv2.INTER_CUBIC)
        cv2.imwrite(str(folder / f'photo{index}.jpg'), noise)
    return folder


def _table_rows(out: str, first_header: str) -> dict[str, list[str]]:
    """The first Markdown table whose header starts with ``first_header``: its rows by first cell (the
    header row under ``first_header``), each as its stripped cells after the first."""
    lines = out.splitlines()
    start = next(index for index, line in enumerate(lines) if line.startswith(f'| {first_header} |'))
    rows = {}
    for line in [lines[start], *lines[start + 2:]]:
        if not line.startswith('|'):
            break
        cells = [cell.strip() for cell in line.strip().strip('|').split('|')]
        rows[cells[0]] = cells[1:]
    return rows


def run(module, monkeypatch: pytest.MonkeyPatch, *args: str) -> None:
    monkeypatch.setattr(sys, 'argv', [module.__name__, *args])
    assert module.main() in (0, None)


def test_outside_scenes(photos: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(outside_scenes, monkeypatch, '--count', '1', '--photos', str(photos), '--out', str(tmp_path))
    assert (tmp_path / '0_left.png').is_file() and 'scene 0: depth' in capsys.readouterr().out


def test_accuracy(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(accuracy, monkeypatch, '--road', '1', '--no-motorcycle', '--photos', str(photos), '--threads', '1',
        '--min-texture', '0.15')
    out = capsys.readouterr().out
    assert '| SGBM |' in out and '| ddlnet_fast + texture 0.15' in out and '[40, 50) dense / own' in out


def test_guided(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(guided, monkeypatch, '--road', '1', '--no-motorcycle', '--photos', str(photos), '--threads', '1',
        '--guidance', 'none')
    out = capsys.readouterr().out
    assert '| SGBM (scene range) |' in out and 'Where the method and SGBM both answer' in out


def test_lidar(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(lidar, monkeypatch, '--sets', 'road-7300000', '--frames', '1', '--densities', '0.05', '--photos', str(photos),
        '--threads', '1')
    out = capsys.readouterr().out
    assert '| LiDAR 5.0% + SGBM, completed |' in out and 'x SGBM-128' in out and '[40, 80)' in out
    # README's LiDAR headline on this frame: completed along surfaces, beyond 40 m well under the
    # default's error (measured 0.474 against 0.879 m) and under the points merely added (1.024).
    rows = _table_rows(out, 'method')
    far = rows['method'].index('[40, 80)')
    completed = float(rows['LiDAR 5.0% + SGBM, completed'][far].split()[0])
    assert completed < 0.8 * float(rows['SGBM hints alone (the default)'][far])
    assert completed < float(rows['LiDAR 5.0% + SGBM'][far].split()[0])


def test_bench_interleaved(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(bench_interleaved, monkeypatch, '--rounds', '1', '--threads', '1')
    out = capsys.readouterr().out
    assert '| OpenCV SGBM 3-way, grey, 128 disp. (SGBM-128) |' in out and 'SGBM hints (full size) |' in out
    assert "the node's default at input_scale 0.5" in out


def test_depth_modes(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(depth_modes, monkeypatch, '--sets', 'road-7300000', '--modes', 'fast', '--rounds', '1', '--threads', '1',
        '--photos', str(photos))
    out = capsys.readouterr().out
    assert '| SGBM-128 | ' in out and '| fast | ' in out and '[held out] road-7300000' in out
    assert "All the sets' frames together" in out and 'road-7300000 [held out] fast' in out


def test_runtimes(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(runtimes, monkeypatch, '--modes', 'fast', '--rounds', '1', '--threads', '1')
    out = capsys.readouterr().out
    assert '| fast (352x160) | torch, NCHW |' in out and '| fast (352x160) | onnxruntime |' in out
    assert '| OpenVINO |' in out        # timed where installed, else why not
    # Each runtime's ms also as a multiple of SGBM-128, timed in the same rounds.
    rows = {line.split('|')[2].strip(): line.split('|')[3:5] for line in out.splitlines() if line.startswith('| fast (')}
    sgbm_ms = float(rows['SGBM-128 (the same rounds)'][0])
    ms, ratio = (float(value) for value in rows['torch, NCHW'])
    assert sgbm_ms > 0 and ratio == pytest.approx(ms / sgbm_ms, rel=0.05, abs=0.02)


def test_error_sources(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(error_sources, monkeypatch, '--road', '1', '--photos', str(photos), '--threads', '1')
    rows = {line.split('|')[1].strip(): [float(v) for v in line.split('|')[2:5]]
            for line in capsys.readouterr().out.splitlines() if line.startswith(('| hint', '| network', '| neither'))}
    assert set(rows) == set(error_sources.CLASSES)
    assert sum(share for share, _, _ in rows.values()) == pytest.approx(1.0, abs=0.002)
    # Where the hint is published, the default and SGBM + fill are the same depth.
    share, default, classical = rows['hint kept']
    assert share > 0.5 and default == pytest.approx(classical, abs=1e-3)
    assert rows['hint replaced'][0] == 0.0          # the default (hint_trust 0) keeps every hint it publishes


def test_matching_floor(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(matching_floor, monkeypatch, '--road', '1', '--photos', str(photos))
    rows = {line.split('|')[1].strip(): float(line.split('|')[2]) for line in capsys.readouterr().out.splitlines()
            if line.startswith('| oracle') or line.startswith('| SGBM')}
    # Started from the truth, the oracle is the more accurate of the two.
    assert rows['oracle window matcher (from the truth)'] < rows['SGBM in range, smoothed']


def test_safety(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(safety, monkeypatch, '--road', '1', '--no-motorcycle', '--photos', str(photos), '--threads', '1',
        '--texture', '0', '0.15', '--margin', '3', '--relative-su', '0', '--photo', '0')
    out = capsys.readouterr().out
    assert '| 0.15 | 0 | 3 | 0 | 0 |' in out and 'Reliability on road' in out and 'Motorcycle (no tests)' not in out


def test_adapt(photos: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(adapt, monkeypatch, '--set', 'road', '--road', '1', '--photos', str(photos), '--max-steps', '2',
        '--threads', '1', '--crop', '64', '128')
    out = capsys.readouterr().out
    assert '| before adaptation |' in out and '| after 2 steps |' in out


def test_bench_inference(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(bench_inference, monkeypatch, '--runs', '1', '--presets', 'fast', '--size', '224x128', '--threads', '1')
    out = capsys.readouterr().out
    assert '| OpenCV SGBM 3-way, 128 disp. |' in out and 'DDL-Net `fast`, PyTorch' in out


@pytest.mark.integration
def test_soak_runs_the_node_under_a_stream() -> None:
    # soak -> bench_node -> a stereo_depth_node process, all on loopback (bench_node sets it).
    command = [sys.executable, '-m', 'bench.soak', '--minutes', '0.25', '--window-minutes', '0.125', '--rate', '4',
               '--width', '224', '--height', '128', '--frames', '2']
    done = subprocess.run(command, capture_output=True, text=True, timeout=240, check=False,
                          cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr[-2000:]
    assert 'depth images' in done.stdout and 'accounting:' in done.stdout and 'node peak RSS:' in done.stdout
    received = int(done.stdout.split('received ')[1].split()[0])
    assert received > 0, done.stdout
    # 15 s hold too few samples for a slope (issue 30: once "+11527 MiB/hour (2 samples)").
    assert 'no slope' in done.stdout and 'MiB/hour' not in done.stdout, done.stdout


def test_rss_trend_reports_a_slope_only_from_enough_samples() -> None:
    from bench.memory import rss_trend
    assert 'no slope' in rss_trend([(0.0, 500.0), (10.0, 532.0)])
    assert '500-532 MiB' in rss_trend([(0.0, 500.0), (10.0, 532.0)])
    growing = [(t, 500.0 + t / 36.0) for t in range(0, 120, 10)]        # +100 MiB/hour
    assert 'slope +100.0 MiB/hour' in rss_trend(growing)
    assert 'slope +0.0 MiB/hour' in rss_trend([(t, 700.0) for t in range(0, 120, 10)])
    assert 'no slope' in rss_trend(growing, warm_up=80)          # 4 samples after the warm-up


def test_temporal(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run(temporal, monkeypatch, '--speeds', '10', '--frames', '2', '--threads', '1')
    out = capsys.readouterr().out
    assert '| 10 m/s (seed 9300000) |' in out and '| all (fused / single) |' in out and 'fusion step:' in out
    assert 'moving vehicle' in out and 'on the single frame' in out
    # Depth over time's headline: fused no worse than the single frame in any bin or on the moving
    # vehicle, and better beyond 40 m (measured: 0.97x there, 0.98-1.00x elsewhere).
    ratios = [float(cell.strip().rstrip('x')) for cell in
              next(line for line in out.splitlines() if line.startswith('| all (fused / single) |')).split('|')[2:7]]
    assert max(ratios) <= 1.01 and ratios[3] < 1.0


@pytest.mark.integration
def test_node_rate_times_the_node_beside_the_library() -> None:
    command = [sys.executable, '-m', 'bench.node_rate', '--modes', 'fast', '--conditions', 'idle', '--seconds', '16',
               '--size', '224x128']
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False,
                          cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr[-2000:]
    row = next(line for line in done.stdout.splitlines() if line.startswith('| idle | fast |'))
    cells = [cell.strip() for cell in row.strip('|').split('|')]
    predict_ms, out_hz, ratio, first = float(cells[2].split()[0]), float(cells[3]), float(cells[4]), float(cells[5])
    # The node published, its first depth came, and the ratio is the product it says it is.
    assert out_hz > 0.5 and 0.0 < first < 20.0, done.stdout
    assert ratio == pytest.approx(out_hz * predict_ms / 1000, abs=0.02)
