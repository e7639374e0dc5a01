"""The any-camera protocol: defaults chosen on selection sets, reported on held-out sets.

Every set has ground truth; none comes from the training renderer (``ddl_core.data.synthetic``).

Selection sets (the defaults were and are chosen on these; looking at them is allowed):

* ``motorcycle``: the real Middlebury 2014 Motorcycle pair (scikit-image, 1/4 size), 2-6 m;
* ``road-7100000``, ``road-7200000``: 8 road scenes each of ``bench/outside_scenes.py``, 1-80 m.

Held-out sets (reported; a default changed after looking at one is disclosed in
docs/benchmarks.md and a fresh held-out set is added):

* ``aloe``: the real Middlebury 2006 Aloe pair at half size (641x555; OpenCV's samples/data
  ``aloeL.jpg``, ``aloeR.jpg``, ``aloeGT.png``, not shipped here: ``--aloe DIR``), f 1870 px,
  B 0.16 m, cx_right - cx_left = 135 px (Middlebury's dmin 270 at full size), 1.0-2.4 m;
* ``motorcycle-crop``: Motorcycle with 104 columns cropped off the left image's left edge and the
  right image's right edge: cx_right - cx_left grows from 31 to 135 px (the scene is the selection
  pair's, the camera is new), 2-6 m;
* ``indoor``: 4 rooms (``room_scene``) seen by a compact camera whose principal points differ by
  16 px (``INDOOR_CAMERA``), 0.3-10 m;
* ``road-7300000``: 3 new road scenes, 1-80 m;
* ``periodic-7400000``: 3 road scenes with fine repetitive facades, 1-80 m;
* ``indoor-offset``: 4 new rooms (seeds 7700000+) seen by the compact camera with cx_right -
  cx_left = 40 px, 0.3-10 m: the fresh held-out set added after a change checked on aloe and the
  crop (SGBM's right border with a negative window start, docs/benchmarks.md);
* ``road-7500000``: 3 new road scenes, 1-80 m: the fresh held-out set added after a change checked
  on road-7300000 (the network's depth that SGBM confirms keeps the network's texture test);
* ``indoor-7800000``: 4 new rooms (seeds 7800000+) seen by the compact camera with cx_right -
  cx_left = 24 px, 0.3-8 m (a window of 176 disparities): the fresh held-out set added after
  the whole-window rule (``ddl_core.baselines.BAND_ABOVE``), which a look at aloe prompted;
* ``indoor-7900000``: 4 new rooms (seeds 7900000+) seen by the compact camera with cx_right -
  cx_left = 56 px, 0.25-8 m (a window of about 200 disparities): the fresh held-out set added after
  the depth modes' whole-window rule (``ddl_core.baselines.WHOLE_WINDOW``), which a look at aloe
  prompted;
* ``motorcycle-crop-64``: Motorcycle with 64 columns cropped (cx_right - cx_left = 95 px), 2-6 m:
  the fresh held-out pair added after the adaptation change (hints withheld, the anchor term)
  that a look at motorcycle-crop and aloe prompted (docs/adaptation.md).

Methods, on the same frames in one run: ``SGBM`` (the strongest plain OpenCV SGBM: 3-way, colour,
padded, over the range's window, ``ddl_core.baselines.sgbm_depth``), ``SGBM in range, smoothed``
(the default's hints alone), and the default (``DepthEstimator.from_checkpoint(...)`` with the range
only), plus ``--variant NAME:key=value,...`` estimators for choosing on selection sets.

Columns, each a ratio against SGBM (<= 1: at least as good):

* ``on SGBM px``: the method's MAE on the pixels where SGBM answers (ground truth in range),
  a pixel the method leaves empty counting as a miss (its error: the true depth), over SGBM's MAE there;
* ``+ fill``: the same with the method's holes row-filled (``ddl_core.fill.background_fill``);
* ``dense``: every method's holes filled the same way, over SGBM + fill;
* ``share``: the share of SGBM's pixels the method publishes; ``sky``: sky pixels published nearer
  than 40 m (phantom obstacles), road only.

Road sets report each scene's 10 m bins beyond 40 m too (the goals hold per scene and bin).

    python -m bench.heldout --aloe /path/to/opencv/samples/data --threads 2
    python -m bench.heldout --sets motorcycle road-7100000 road-7200000 --variant 'margin0:texture_margin=0'
    python -m bench.heldout --sets aloe --aloe DIR --export out/aloe     # a folder for ddl-adapt
    python -m bench.heldout --aloe DIR --save-frames out/heldout_frames  # for bench/predict_frames.py
    python -m bench.heldout --aloe DIR --method-dir before:out/before    # its maps scored beside the default
    python -m bench.heldout --sets motorcycle --range 1 6 --variant 'full:hint_full_size_disparities=0'
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bench.accuracy import Frame, motorcycle_frames
from bench.outside_scenes import DEFAULT_PHOTOS, INDOOR_CAMERA, indoor_frames, outside_road_frames
from ddl_core.baselines import sgbm_depth
from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.fill import background_fill
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import sgbm_hints
from ddl_core.inference import DepthEstimator

FAR_BINS = ((40.0, 50.0), (50.0, 60.0), (60.0, 70.0), (70.0, 80.0))
SELECTION = ('motorcycle', 'road-7100000', 'road-7200000')
HELD_OUT = ('aloe', 'motorcycle-crop', 'indoor', 'road-7300000', 'periodic-7400000', 'indoor-offset', 'road-7500000',
            'indoor-7800000', 'motorcycle-crop-64', 'indoor-7900000')
#: f (px), B (m) and doffs (px) of Middlebury 2006 at full size (its site: f 3740 px, B 160 mm;
#: Aloe's dmin 270 px); the half-size pair divides f and doffs by 2.
ALOE_FULL = (3740.0, 0.160, 270.0)
#: The fresh indoor held-out sets: cx_right - cx_left (px), first seed, depth range (m). indoor-offset
#: came after the right-border fix was checked on aloe and the crop; indoor-7800000 after the
#: whole-window rule, which a look at aloe prompted.
FRESH_INDOOR = {'indoor-offset': (40.0, 7_700_000, (0.3, 10.0)), 'indoor-7800000': (24.0, 7_800_000, (0.3, 8.0)),
                'indoor-7900000': (56.0, 7_900_000, (0.25, 8.0))}
#: Columns cut from the Motorcycle pair: for ``motorcycle-crop`` (cx_right - cx_left: 31 -> 135 px),
#: and for the fresh ``motorcycle-crop-64`` (31 -> 95 px), added after the adaptation change that
#: a look at motorcycle-crop and aloe prompted.
MOTORCYCLE_CROPS = {'motorcycle-crop': 104, 'motorcycle-crop-64': 64}

Method = Callable[[np.ndarray, np.ndarray, StereoCamera], np.ndarray]


@dataclass(frozen=True)
class SceneSet:
    name: str
    frames: list[Frame]
    depth_range: tuple[float, float]
    road: bool


def aloe_frames(folder: Path) -> list[Frame]:
    """The Aloe pair at half size from OpenCV's samples/data (aloeL.jpg, aloeR.jpg, aloeGT.png)."""
    images = []
    for name in ('aloeL.jpg', 'aloeR.jpg'):
        image = cv2.imread(str(folder / name), cv2.IMREAD_COLOR)
        if image is None:
            raise SystemExit(f'bench/heldout.py: cannot read {folder / name} (OpenCV samples/data; give --aloe DIR)')
        images.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    truth = cv2.imread(str(folder / 'aloeGT.png'), cv2.IMREAD_UNCHANGED)
    if truth is None:
        raise SystemExit(f'bench/heldout.py: cannot read {folder / "aloeGT.png"}')
    height, width = images[0].shape[0] // 2, images[0].shape[1] // 2
    left, right = (np.asarray(cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)) for image in images)
    # Full-size disparity in grey levels, 0 unknown: nearest-neighbour to half size, halved.
    disparity = cv2.resize(truth.astype(np.float32), (width, height), interpolation=cv2.INTER_NEAREST) / 2.0
    focal, baseline, doffs = ALOE_FULL[0] / 2, ALOE_FULL[1], ALOE_FULL[2] / 2
    cx = (width - 1) / 2
    camera = StereoCamera(fx=focal, fy=focal, cx_left=cx, cx_right=cx + doffs, cy=(height - 1) / 2,
                          baseline=baseline, width=width, height=height)
    with np.errstate(divide='ignore'):
        depth = np.where(disparity > 0, focal * baseline / (disparity + doffs), np.nan).astype(np.float32)
    return [(left, right, depth, camera)]


def cropped_pair(frame: Frame, columns: int) -> Frame:
    """``frame`` with ``columns`` cut off the left image's left edge and the right image's right edge:
    cx_left drops by ``columns``, so every in-image disparity shrinks by it (a known new offset)."""
    left, right, depth, camera = frame
    width = camera.width - columns
    cropped = StereoCamera(fx=camera.fx, fy=camera.fy, cx_left=camera.cx_left - columns, cx_right=camera.cx_right,
                           cy=camera.cy, baseline=camera.baseline, width=width, height=camera.height)
    return (np.ascontiguousarray(left[:, columns:]), np.ascontiguousarray(right[:, :width]),
            np.ascontiguousarray(depth[:, columns:]), cropped)


def load_set(name: str, *, aloe: Path | None, photos: Path) -> SceneSet:
    if name == 'motorcycle':
        return SceneSet(name, motorcycle_frames(), (2.0, 6.0), False)
    if name in MOTORCYCLE_CROPS:
        return SceneSet(name, [cropped_pair(motorcycle_frames()[0], MOTORCYCLE_CROPS[name])], (2.0, 6.0), False)
    if name == 'aloe':
        if aloe is None:
            raise SystemExit('bench/heldout.py: the aloe set needs --aloe DIR (OpenCV samples/data)')
        return SceneSet(name, aloe_frames(aloe), (1.0, 2.4), False)
    if name == 'indoor':
        return SceneSet(name, indoor_frames(4, photos=photos), (0.3, 10.0), False)
    if name in FRESH_INDOOR:
        offset, first_seed, depth_range = FRESH_INDOOR[name]
        camera = dataclasses.replace(INDOOR_CAMERA, cx_right=INDOOR_CAMERA.cx_left + offset)
        return SceneSet(name, indoor_frames(4, photos=photos, first_seed=first_seed, camera=camera), depth_range, False)
    kind, _, seed = name.partition('-')
    if kind in ('road', 'periodic') and seed.isdigit():
        count = 8 if name in SELECTION else 3
        frames = outside_road_frames(count, photos=photos, first_seed=int(seed), periodic=kind == 'periodic')
        return SceneSet(name, frames, (1.0, 80.0), True)
    raise SystemExit(f'bench/heldout.py: unknown set {name!r}')


@dataclass
class Tally:
    """Sums of one method on one scope (a set, or a scene's bin)."""

    sums: dict[str, float] = field(default_factory=lambda: dict.fromkeys(
        ('sgbm_px', 'miss', 'miss_sgbm', 'filled', 'published', 'dense', 'dense_sgbm', 'gt', 'sky', 'sky_near'), 0.0))

    def add(self, key: str, value: float) -> None:
        self.sums[key] += value

    def ratio(self, top: str, bottom: str) -> float:
        return self.sums[top] / self.sums[bottom] if self.sums[bottom] else float('nan')


def score(depth: np.ndarray, sgbm: np.ndarray, gt: np.ndarray, scope: np.ndarray, tally: Tally, *,
          road: bool) -> None:
    """Add one frame of a method to ``tally`` over the ground-truth pixels in ``scope``."""
    with np.errstate(invalid='ignore'):
        published = np.isfinite(depth) & (depth > 0)
        sgbm_valid = np.isfinite(sgbm) & (sgbm > 0)
    truth = np.nan_to_num(gt)
    miss_error = np.where(published, np.abs(np.nan_to_num(depth) - truth), truth)
    filled = np.nan_to_num(background_fill(depth)[0])
    sgbm_filled = np.nan_to_num(background_fill(sgbm)[0])
    on_sgbm = scope & sgbm_valid
    tally.add('sgbm_px', float(on_sgbm.sum()))
    tally.add('miss', float(miss_error[on_sgbm].sum()))
    tally.add('miss_sgbm', float(np.abs(sgbm - truth)[on_sgbm].sum()))
    tally.add('filled', float(np.abs(filled - truth)[on_sgbm].sum()))
    tally.add('published', float((on_sgbm & published).sum()))
    tally.add('dense', float(np.abs(filled - truth)[scope].sum()))
    tally.add('dense_sgbm', float(np.abs(sgbm_filled - truth)[scope].sum()))
    tally.add('gt', float(scope.sum()))
    if road:
        sky = ~np.isfinite(gt)
        with np.errstate(invalid='ignore'):
            tally.add('sky', float(sky.sum()))
            tally.add('sky_near', float((sky & published & (depth < 40.0)).sum()))


def saved_method(folder: Path, set_name: str, frames: list[Frame]) -> Method:
    """A method whose depth maps were computed elsewhere (``bench/predict_frames.py``), frame by frame."""
    maps = iter([np.load(folder / f'{set_name}_{index:03d}.npy') for index in range(len(frames))])

    def saved(left: np.ndarray, right: np.ndarray, camera: StereoCamera) -> np.ndarray:
        return next(maps)
    return saved


def save_frames(scene_set: SceneSet, folder: Path) -> None:
    """Each frame as <set>_<index>.npz (left, right, depth, camera as JSON, depth_range)."""
    import json
    folder.mkdir(parents=True, exist_ok=True)
    for index, (left, right, depth, camera) in enumerate(scene_set.frames):
        np.savez_compressed(folder / f'{scene_set.name}_{index:03d}.npz', left=left, right=right, depth=depth,
                            camera=json.dumps(camera.__dict__), depth_range=np.array(scene_set.depth_range))


def methods_for(checkpoint: Path, depth_range: tuple[float, float], *, threads: int | None,
                variants: list[tuple[str, dict[str, Any]]], with_default: bool = True) -> dict[str, Method]:
    """SGBM (every table's reference), then with ``with_default`` the default's hints alone and the
    default, then the variants: estimators with those options."""
    low, high = depth_range

    def sgbm(left: np.ndarray, right: np.ndarray, camera: StereoCamera) -> np.ndarray:
        return sgbm_depth(left, right, camera, min_depth=low, max_depth=high)

    def hints_alone(left: np.ndarray, right: np.ndarray, camera: StereoCamera) -> np.ndarray:
        return sgbm_hints(left, right, camera, min_depth=low, max_depth=high).depth

    methods: dict[str, Method] = {'SGBM': sgbm}
    if with_default:
        methods['SGBM in range, smoothed'] = hints_alone
    for label, options in [*([('default', {})] if with_default else []), *variants]:
        estimator = DepthEstimator.from_checkpoint(checkpoint, num_threads=threads, min_depth=low, max_depth=high,
                                                   **options)

        def network(left: np.ndarray, right: np.ndarray, camera: StereoCamera,
                    estimator: DepthEstimator = estimator) -> np.ndarray:
            return estimator.predict(left, right, camera).depth
        methods[label] = network
    return methods


Bins = dict[tuple[int, int], dict[str, Tally]]


def run_set(scene_set: SceneSet, methods: dict[str, Method]) -> tuple[dict[str, Tally], Bins, dict[str, float]]:
    """(per method: the set's tally; per (scene, far bin): per method; ms per frame)."""
    low, high = scene_set.depth_range
    overall = {name: Tally() for name in methods}
    bins: Bins = {}
    seconds = dict.fromkeys(methods, 0.0)
    for index, (left, right, gt, camera) in enumerate(scene_set.frames):
        outputs = {}
        for name, method in methods.items():
            started = time.perf_counter()
            outputs[name] = method(left, right, camera)
            seconds[name] += time.perf_counter() - started
        with np.errstate(invalid='ignore'):
            has_gt = np.isfinite(gt) & (gt >= low) & (gt < high)
        for name, depth in outputs.items():
            score(depth, outputs['SGBM'], gt, has_gt, overall[name], road=scene_set.road)
            if scene_set.road:
                for bin_index, (near, far) in enumerate(FAR_BINS):
                    with np.errstate(invalid='ignore'):
                        scope = has_gt & (gt >= near) & (gt < far)
                    tally = bins.setdefault((index, bin_index), {}).setdefault(name, Tally())
                    score(depth, outputs['SGBM'], gt, scope, tally, road=False)
    ms = {name: 1000 * value / len(scene_set.frames) for name, value in seconds.items()}
    return overall, bins, ms


def set_table(scene_set: SceneSet, overall: dict[str, Tally], ms: dict[str, float]) -> str:
    low, high = scene_set.depth_range
    camera = scene_set.frames[0][3]
    lines = [f'### {scene_set.name} ({len(scene_set.frames)} frame(s), {camera.width}x{camera.height}, '
             f'cx_left - cx_right {camera.cx_offset:+.1f} px, range {low:g}-{high:g} m)', '',
             '| method | on SGBM px (MAE) | + fill | dense (MAE) | share of SGBM px | sky < 40 m | ms/frame |',
             '|---|---|---|---|---|---|---|']
    sgbm = overall['SGBM']
    for name, tally in overall.items():
        on_px = tally.ratio('miss', 'miss_sgbm')
        sky = f'{tally.ratio("sky_near", "sky"):.1%}' if scene_set.road else ''
        lines.append(f'| {name} | {on_px:.2f} ({tally.ratio("miss", "sgbm_px"):.3f} vs {sgbm.ratio("miss", "sgbm_px"):.3f}) | '
                     f'{tally.ratio("filled", "miss_sgbm"):.2f} | {tally.ratio("dense", "dense_sgbm"):.2f} '
                     f'({tally.ratio("dense", "gt"):.3f}) | {tally.ratio("published", "sgbm_px"):.3f} | {sky} | '
                     f'{ms[name]:.0f} |')
    return '\n'.join(lines)


def bins_table(scene_set: SceneSet, bins: Bins, method: str) -> str:
    """Per scene and far bin: on SGBM px / + fill / dense ratios and the share of SGBM's pixels."""
    head = '| scene | ' + ' | '.join(f'[{a:g}, {b:g})' for a, b in FAR_BINS) + ' |'
    lines = [f'{method}, per scene and bin beyond 40 m: on SGBM px / + fill / dense (share of SGBM px)', '',
             head, '|---|' + '---|' * len(FAR_BINS)]
    for scene in range(len(scene_set.frames)):
        cells = []
        for bin_index in range(len(FAR_BINS)):
            tally = bins.get((scene, bin_index), {}).get(method)
            if tally is None or not tally.sums['sgbm_px']:
                cells.append('')
                continue
            cells.append(f'{tally.ratio("miss", "miss_sgbm"):.2f} / {tally.ratio("filled", "miss_sgbm"):.2f} / '
                         f'{tally.ratio("dense", "dense_sgbm"):.2f} ({tally.ratio("published", "sgbm_px"):.3f})')
        lines.append(f'| {scene} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def goal_lines(name: str, scene_set: SceneSet, overall: dict[str, Tally], bins: Bins, method: str) -> list[str]:
    """The any-camera goals for ``method`` on one set, each with its numbers."""
    tally = overall[method]
    if not scene_set.road:
        on_px, dense = tally.ratio('miss', 'miss_sgbm'), tally.ratio('dense', 'dense_sgbm')
        share = tally.ratio('published', 'sgbm_px')
        return [f'| {name} | on SGBM px {on_px:.2f} ({"met" if on_px <= 1 else "NOT met"}) | '
                f'dense {dense:.2f} (goal 0.85) | share {share:.3f} ({"met" if share >= 0.97 else "NOT met"}) | |']
    ratios, shares = [], []
    for _, per_method in sorted(bins.items()):
        each = per_method.get(method)
        if each is not None and each.sums['sgbm_px']:
            ratios.append(each.ratio('miss', 'miss_sgbm'))
            shares.append(each.ratio('published', 'sgbm_px'))
    worst, low_share = max(ratios, default=float('nan')), min(shares, default=float('nan'))
    met = sum(r <= 1 for r in ratios)
    sky = tally.ratio('sky_near', 'sky')
    return [f'| {name} | bins on SGBM px: {met} of {len(ratios)} <= 1 (worst {worst:.2f}) | '
            f'dense {tally.ratio("dense", "dense_sgbm"):.2f} (goal 0.7) | lowest bin share {low_share:.3f} '
            f'({"met" if low_share >= 0.97 else "NOT met"}) | sky {sky:.1%} ({"met" if sky <= 0.02 else "NOT met"}) |']


def export_folder(scene_set: SceneSet, folder: Path) -> None:
    """Write a set as ``ddl-adapt``'s folder source: L/, R/ (PNG), D/ (.npy metres), cam.yaml."""
    import yaml
    camera = scene_set.frames[0][3]
    if any(frame[3] != camera for frame in scene_set.frames):
        raise SystemExit(f'bench/heldout.py: {scene_set.name} has more than one camera; a folder takes one')
    for name in ('L', 'R', 'D'):
        (folder / name).mkdir(parents=True, exist_ok=True)
    for index, (left, right, depth, _) in enumerate(scene_set.frames):
        cv2.imwrite(str(folder / 'L' / f'{index:04d}.png'), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(folder / 'R' / f'{index:04d}.png'), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
        np.save(folder / 'D' / f'{index:04d}.npy', depth.astype(np.float32))
    fields = ('fx', 'fy', 'cx_left', 'cx_right', 'cy', 'baseline', 'width', 'height')
    (folder / 'cam.yaml').write_text(yaml.safe_dump({key: getattr(camera, key) for key in fields}))
    low, high = scene_set.depth_range
    print(f'wrote {len(scene_set.frames)} pair(s) of {scene_set.name} to {folder}; adapt with\n'
          f'  ddl-adapt --left-dir {folder}/L --right-dir {folder}/R --camera-file {folder}/cam.yaml '
          f'--depth-dir {folder}/D --min-depth {low:g} --max-depth {high:g} --out {folder}/adapted.pt --minutes 10')


def parse_variant(text: str) -> tuple[str, dict[str, Any]]:
    label, _, body = text.partition(':')
    options: dict[str, Any] = {}
    for item in filter(None, body.split(',')):
        key, _, value = item.partition('=')
        for convert in (int, float):
            try:
                options[key] = convert(value)
                break
            except ValueError:
                continue
        else:
            options[key] = {'true': True, 'false': False}.get(value.lower(), value)
    return label, options


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument('--sets', nargs='+', default=list(HELD_OUT), help=f'selection: {SELECTION}; held out: {HELD_OUT}')
    parser.add_argument('--aloe', type=Path, default=None, help='folder with aloeL.jpg, aloeR.jpg, aloeGT.png')
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--variant', action='append', default=[],
                        help="another estimator, NAME:key=value,... (DepthEstimator options)")
    parser.add_argument('--bins-of', default='default', help='the method whose per-scene bins are printed')
    parser.add_argument('--range', nargs=2, type=float, default=None, metavar=('MIN', 'MAX'),
                        help="every set's depth range instead of its own (m; probes, e.g. a wider window)")
    parser.add_argument('--threads', type=int, default=None)
    parser.add_argument('--out', type=Path, default=None, help='also write the report to this Markdown file')
    parser.add_argument('--save-frames', type=Path, default=None,
                        help='save every frame of the sets here instead of scoring (for bench/predict_frames.py)')
    parser.add_argument('--method-dir', action='append', default=[],
                        help='NAME:DIR, depth maps <set>_<index>.npy from bench/predict_frames.py, scored as a method')
    parser.add_argument('--export', type=Path, default=None,
                        help="write the (first) set as ddl-adapt's folder source here instead of scoring")
    args = parser.parse_args()
    if args.export is not None:
        export_folder(load_set(args.sets[0], aloe=args.aloe, photos=args.photos), args.export)
        return 0
    if args.save_frames is not None:
        for name in args.sets:
            save_frames(load_set(name, aloe=args.aloe, photos=args.photos), args.save_frames)
        print(f'wrote the frames of {", ".join(args.sets)} to {args.save_frames}')
        return 0
    variants = [parse_variant(text) for text in args.variant]
    reports, goals = [], ['| set | goal 1 | goal 2 (reported) | density | sky |', '|---|---|---|---|---|']
    for name in args.sets:
        scene_set = load_set(name, aloe=args.aloe, photos=args.photos)
        if args.range is not None:
            scene_set = dataclasses.replace(scene_set, depth_range=(args.range[0], args.range[1]))
        role = 'selection' if name in SELECTION else 'held out'
        methods = methods_for(args.checkpoint, scene_set.depth_range, threads=args.threads, variants=variants)
        for text in args.method_dir:
            label, _, folder = text.partition(':')
            methods[label] = saved_method(Path(folder), name, scene_set.frames)
        overall, bins, ms = run_set(scene_set, methods)
        reports.append(set_table(scene_set, overall, ms).replace('### ', f'### [{role}] ', 1))
        if scene_set.road:
            for method in dict.fromkeys(['default', args.bins_of, *[label for label, _ in variants],
                                         *[t.partition(':')[0] for t in args.method_dir]]):
                if method in methods:
                    reports.append(bins_table(scene_set, bins, method))
        for method in ['default', *[label for label, _ in variants], *[t.partition(':')[0] for t in args.method_dir]]:
            goals += goal_lines(f'{name} [{role}] {method}', scene_set, overall, bins, method)
        print(reports[-1] if not scene_set.road else '\n\n'.join(reports[-2:]), flush=True)
    reports.append('Goals (the any-camera issue):\n\n' + '\n'.join(goals))
    text = '\n\n'.join(reports)
    print('\n' + reports[-1])
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
