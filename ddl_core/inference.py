"""DepthEstimator: numpy stereo pair + StereoCamera in, metric depth out."""
from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F

from ddl_core.depth_modes import DEFAULT_DEPTH_MODE, mode_settings
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import Hints, depth_hints, merge_hints, sgbm_hints
from ddl_core.memory_format import FormatChooser
from ddl_core.model import DDLNet, DepthNetwork
from ddl_core.model.fusion import optimise_for_inference
from ddl_core.model.planes import make_depth_planes
from ddl_core.postprocess import PostProcessing, no_estimate_mask
from ddl_core.threads import ThreadChooser

__all__ = ['NODE_DEFAULTS', 'PRECISE_SUBPIXEL_RADIUS', 'DepthEstimator', 'DepthResult', 'DepthSettings',
           'PostProcessing', 'as_rgb_float', 'no_estimate_mask']

FloatMap = npt.NDArray[np.float32]
#: "Not given": the option keeps ``post``'s value.
_KEEP: Any = object()

#: The node's (and the estimator's) default tests and guidance, as keyword options; from
#: ``PostProcessing()``'s defaults (docs/history.md, "No phantom obstacles", says why these).
NODE_DEFAULTS: dict[str, Any] = {name: getattr(PostProcessing(), name)
                                 for name in ('min_texture', 'texture_margin', 'texture_noise_ratio', 'guidance')}
#: The sub-pixel refinement's radius for the most accurate depth (``subpixel_radius``; off by
#: default: it costs about as much again as OpenCV SGBM, docs/node.md, "Sharper at range").
PRECISE_SUBPIXEL_RADIUS = 3


@dataclass(frozen=True)
class DepthResult:
    """Maps are float32 (H, W) at ``camera``'s resolution."""

    depth: FloatMap              # metres along optical z; NaN where there is no estimate
    scale_uncertainty: FloatMap  # SU, metres
    confidence: FloatMap         # coarse-stage peak probability mass in [0, 1]
    coarse_depth: FloatMap       # metres
    camera: StereoCamera         # the camera of these maps
    min_depth: float             # the depth range (m) and plane count that produced them
    max_depth: float
    num_planes: int
    #: With ``fill_holes``: True where ``depth`` was filled in (no estimate of the network's own;
    #: their scale_uncertainty is +inf). Otherwise None.
    filled: npt.NDArray[np.bool_] | None = None
    #: The share of pixels that had a hint (0 without guidance), and where a hint's own value was
    #: published (their SU is the hint's precision), or None without hints.
    hint_density: float = 0.0
    hinted: npt.NDArray[np.bool_] | None = None
    #: With SGBM hints: where SGBM's own answer replaced the network's depth (``classical_check``).
    classical: npt.NDArray[np.bool_] | None = None
    #: With a topic's hints and ``hint_completion``: where the depth is the completed hints' or fused
    #: with them (``ddl_core.completion``), and how many hints were dropped as outliers.
    completed: npt.NDArray[np.bool_] | None = None
    hint_outliers: int = 0


def as_rgb_float(image: npt.NDArray[np.generic]) -> npt.NDArray[np.float32]:
    """(H, W, 3) float32 RGB in [0, 1] of a uint8, uint16 or float image (grey repeated)."""
    if image.dtype == np.uint8:
        scaled = image.astype(np.float32) / 255.0
    elif image.dtype == np.uint16:
        scaled = image.astype(np.float32) / 65535.0
    elif np.issubdtype(image.dtype, np.floating):
        scaled = image.astype(np.float32)
    else:
        raise ValueError(f'images must be uint8, uint16 or float, got {image.dtype}')
    if scaled.ndim == 2:
        scaled = np.repeat(scaled[:, :, None], 3, axis=2)
    return scaled


@dataclass(frozen=True)
class DepthSettings:
    """Everything ``predict`` reads that may change between frames; the estimator swaps it whole
    (``DepthEstimator.settings = ...``), so a frame never mixes old and new values."""

    min_depth: float
    max_depth: float
    num_planes: int
    output_resolution: Literal['input', 'network'] = 'input'
    post: PostProcessing = PostProcessing()
    input_scale: float = 1.0      # resize factor of both images before the network

    def __post_init__(self) -> None:
        if not 0 < self.input_scale <= 4:
            raise ValueError(f'input_scale must be in (0, 4], got {self.input_scale}')
        if not 0 < self.min_depth < self.max_depth:
            raise ValueError(f'need 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}')
        if self.num_planes < 2:
            raise ValueError(f'num_planes must be >= 2, got {self.num_planes}')
        if self.output_resolution not in ('input', 'network'):
            raise ValueError(f"output_resolution must be 'input' or 'network', got {self.output_resolution!r}")


class DepthEstimator:
    """Runs DDL-Net on rectified pairs of any size, then its post-processing (``ddl_core.postprocess``).

    ``from_checkpoint(path)`` with no options behaves as ``stereo_depth_node`` does by default
    (depth mode ``balanced``, ``PostProcessing()``);
    ``post=PostProcessing.bare()`` gives the network as it is. The keyword options override single
    fields of ``post`` (``min_texture=None`` or 0 turns the texture test off, and so on).
    ``input_scale`` resizes both images (and the camera, exactly) before the network; maps come back
    at the input resolution (``output_resolution='input'``, nearest-neighbour so no depth is mixed
    across edges, and then post-processed with the images and hints at that resolution) or at the
    network's (post-processed there). ``depth_mode`` (``fast``, ``balanced``, ``accurate``;
    ``ddl_core.depth_modes``) sets ``input_scale``, ``hint_phases`` and
    ``hint_full_size_disparities`` where they are not given (a ``post`` given keeps its own two);
    None (the constructor's default): each
    at its own default, which are ``accurate``'s. ``from_checkpoint`` defaults to ``balanced``, as
    the node does. ``min_depth``/``max_depth``/``num_planes`` override the
    checkpoint's cost-volume defaults. ``compile=True`` wraps the network in ``torch.compile``.
    ``memory_format``: ``channels_last`` (default), ``contiguous`` (NCHW) or ``auto`` (the first
    frames alternate, then the faster stays: ``ddl_core.memory_format``; ``memory_format_in_use``).
    ``num_threads``: the CPU threads of torch and OpenCV for each ``predict``; None (the default):
    measured on the frames, the fastest of all the cores available down to one, and measured again
    when frame times jump (another process took a core: ``ddl_core.threads``; ``threads_in_use``).
    Both pools are process-wide: the count is set at the start of each ``predict``.
    ``guidance`` says where depth hints come from: ``none``; ``sgbm`` (``ddl_core.guidance.sgbm_hints``
    on the same pair, matched at ``hint_scale`` of the size); ``topic`` (only those passed to
    ``predict``); ``sgbm+topic`` (those passed, SGBM's where they have none). A guided checkpoint
    takes them into its planes and publishes a hint's own value where its trust head prefers the
    hint to its own depth; an unguided one keeps a hint's value where its disparity is within
    ``hint_agreement`` px of the hint's (0 = never). With ``topic`` and ``sgbm+topic``,
    ``hint_completion`` (default on) then carries the given hints along surfaces and fuses them with
    the depth by uncertainty (``ddl_core.completion``).
    """

    def __init__(self, model: DepthNetwork, *, device: str | torch.device = 'cpu',
                 num_threads: int | None = None, depth_mode: str | None = None,
                 input_scale: float | object = _KEEP,
                 min_depth: float | None = None, max_depth: float | None = None,
                 num_planes: int | None = None,
                 output_resolution: Literal['input', 'network'] = 'input',
                 compile: bool = False, memory_format: str = 'channels_last', post: PostProcessing | None = None,
                 max_scale_uncertainty: float | None | object = _KEEP, fill_holes: bool | object = _KEEP,
                 occlusion_fill: bool | object = _KEEP,
                 min_texture: float | None | object = _KEEP, texture_margin: int | object = _KEEP,
                 texture_noise_ratio: float | object = _KEEP, max_photometric_error: float | None | object = _KEEP,
                 subpixel_radius: int | object = _KEEP, guidance: str | object = _KEEP,
                 hint_scale: float | object = _KEEP, hint_smoothing: float | object = _KEEP,
                 hint_full_size_disparities: int | object = _KEEP, hint_phases: int | object = _KEEP,
                 hint_agreement: float | object = _KEEP, hint_trust: float | object = _KEEP,
                 classical_check: bool | object = _KEEP, classical_tolerance: float | object = _KEEP,
                 hint_texture_margin: int | object = _KEEP, hint_texture_colour: float | object = _KEEP,
                 hint_texture_share: float | object = _KEEP, hint_plain_patch: int | object = _KEEP,
                 hint_completion: bool | object = _KEEP):
        config = model.config
        if depth_mode is not None:      # the mode's values where the option is not given
            preset = mode_settings(depth_mode)
            if input_scale is _KEEP:
                input_scale = preset['input_scale']
            if hint_phases is _KEEP and post is None:       # an explicit post keeps its own
                hint_phases = preset['hint_phases']
            if hint_full_size_disparities is _KEEP and post is None:
                hint_full_size_disparities = preset['hint_full_size_disparities']
        options = dict(max_scale_uncertainty=max_scale_uncertainty, fill_holes=fill_holes,
                       occlusion_fill=occlusion_fill, min_texture=min_texture,
                       texture_margin=texture_margin, texture_noise_ratio=texture_noise_ratio,
                       max_photometric_error=max_photometric_error, subpixel_radius=subpixel_radius,
                       guidance=guidance, hint_scale=hint_scale, hint_smoothing=hint_smoothing,
                       hint_full_size_disparities=hint_full_size_disparities, hint_phases=hint_phases,
                       hint_agreement=hint_agreement, hint_trust=hint_trust,
                       classical_check=classical_check, classical_tolerance=classical_tolerance,
                       hint_texture_margin=hint_texture_margin, hint_texture_colour=hint_texture_colour,
                       hint_texture_share=hint_texture_share, hint_plain_patch=hint_plain_patch,
                       hint_completion=hint_completion)
        # None (the old "off") is 0 for the thresholds.
        changes = {name: (0.0 if value is None else value) for name, value in options.items() if value is not _KEEP}
        self.settings = DepthSettings(
            min_depth=float(config.min_depth if min_depth is None else min_depth),
            max_depth=float(config.max_depth if max_depth is None else max_depth),
            num_planes=int(config.num_planes if num_planes is None else num_planes),
            output_resolution=output_resolution, post=(post or PostProcessing()).replace(**changes),
            input_scale=1.0 if input_scale is _KEEP else float(input_scale))  # type: ignore[arg-type]
        if num_threads is not None and num_threads < 1:
            raise ValueError(f'num_threads must be >= 1 (or None: measured), got {num_threads}')
        #: The CPU threads each predict runs with (``ddl_core.threads``: fixed, or measured).
        self.threads = ThreadChooser(num_threads)
        self._threads_settings: DepthSettings | None = None
        self.device = torch.device(device)
        self.model: DepthNetwork
        #: The memory format the network runs in (``ddl_core.memory_format``; ``auto``: measured on
        #: the first frames). ``memory_format_in_use`` says which.
        self.formats = FormatChooser(memory_format if isinstance(model, DDLNet) else 'channels_last')
        self._contiguous_model: DepthNetwork | None = None
        if isinstance(model, DDLNet):
            # BatchNorm folded into the convolutions: the same function, fewer passes over memory.
            self.model = optimise_for_inference(model).to(self.device)
            self._contiguous_model = self._contiguous_copy()
            if compile:
                # Opt-in: the first call per input size compiles (tens of seconds on a CPU).
                self.model = torch.compile(self.model, dynamic=False)  # type: ignore[assignment]
        else:
            self.model = model
        #: An exported ONNX graph has one input size; inputs are padded up to it.
        self.fixed_input_size: tuple[int, int] | None = getattr(model, 'input_size', None)

    # Read-only views of the current settings (change them by assigning ``settings``).
    @property
    def min_depth(self) -> float:
        return self.settings.min_depth

    @property
    def max_depth(self) -> float:
        return self.settings.max_depth

    @property
    def num_planes(self) -> int:
        return self.settings.num_planes

    @property
    def post(self) -> PostProcessing:
        return self.settings.post

    @property
    def input_scale(self) -> float:
        return self.settings.input_scale

    def with_changes(self, **changes: Any) -> DepthSettings:
        """The current settings with some fields changed: range fields directly, the rest in ``post``."""
        own = {key: changes.pop(key) for key in ('min_depth', 'max_depth', 'num_planes', 'output_resolution',
                                                 'input_scale')
               if key in changes}
        return dataclasses.replace(self.settings, post=self.settings.post.replace(**changes), **own)

    @classmethod
    def from_checkpoint(cls, path: str | Path, *, device: str | torch.device = 'cpu',
                        depth_mode: str | None = DEFAULT_DEPTH_MODE, **options: object) -> DepthEstimator:
        from ddl_core.checkpoint import load_checkpoint
        model, _ = load_checkpoint(path, device=device)
        return cls(model, device=device, depth_mode=depth_mode, **options)  # type: ignore[arg-type]

    @classmethod
    def from_onnx(cls, path: str | Path, *, num_threads: int | None = None,
                  depth_mode: str | None = None, **options: object) -> DepthEstimator:
        """Run an exported model (``ddl-export``) with onnxruntime on the CPU. An exported graph
        has one input size, so no depth mode by default (``input_scale`` 1: export at the size the
        network sees, e.g. ``--width 441 --height 200`` for ``balanced`` at 881x400)."""
        from ddl_core.onnx_backend import OnnxDDLNet  # onnxruntime is optional
        network = OnnxDDLNet(path, num_threads=num_threads)
        # onnxruntime's own threads are fixed when its session starts; torch's and OpenCV's (the
        # hints, the post-processing) follow num_threads, measured where it is None.
        return cls(network, depth_mode=depth_mode, num_threads=num_threads, **options)  # type: ignore[arg-type]

    def load_weights(self, model: DDLNet) -> None:
        """Run ``model``'s current weights from the next ``predict`` on (e.g. after adapting it);
        the swap is one assignment, so a predict in flight finishes with the old weights."""
        if not isinstance(self.model, DDLNet):
            raise ValueError('load_weights needs a PyTorch estimator, not an ONNX one')
        self.model = optimise_for_inference(model).to(self.device)
        self._contiguous_model = self._contiguous_copy()

    def _contiguous_copy(self) -> DepthNetwork | None:
        """The network with NCHW conv weights, where a format other than channels-last may run."""
        if self.formats.chosen == 'channels_last' or not isinstance(self.model, DDLNet):
            return None
        copy_ = copy.deepcopy(self.model)
        for module in copy_.modules():
            if isinstance(module, torch.nn.Conv2d):
                module.weight.data = module.weight.data.contiguous()
        return copy_

    @property
    def memory_format_in_use(self) -> str:
        return self.formats.in_use

    @property
    def threads_in_use(self) -> str:
        """The CPU threads: '2' (fixed), 'auto: 1' (measured), or 'auto (measuring)'."""
        return self.threads.in_use

    def _set_threads(self, settings: DepthSettings) -> int:
        """The thread count for this predict, set in torch and OpenCV."""
        if settings is not self._threads_settings:
            if self._threads_settings is not None:
                self.threads.reset('settings changed')      # another mode: another amount of work per frame
            self._threads_settings = settings
        # The threads are measured first (the memory format held meanwhile): a starved thread costs
        # a frame many times over, a format at most a few tens of percent.
        count = self.threads.fixed if self.threads.fixed is not None else self.threads.next()
        if torch.get_num_threads() != count:
            torch.set_num_threads(count)
        if cv2.getNumThreads() != count:
            cv2.setNumThreads(count)
        return count

    def network_camera(self, camera: StereoCamera, settings: DepthSettings | None = None) -> StereoCamera:
        """The camera of the images the network sees (after ``input_scale``)."""
        scale = (settings or self.settings).input_scale
        if scale == 1.0:
            return camera
        multiple = self.model.config.size_multiple
        width = max(multiple, int(round(camera.width * scale)))
        height = max(multiple, int(round(camera.height * scale)))
        return camera.resized(width, height)

    def network_input_size(self, camera: StereoCamera, settings: DepthSettings | None = None) -> tuple[int, int]:
        """(height, width) of the network's input for ``camera``'s images: after ``input_scale``,
        padded up to the model's size multiple (not to an ONNX export's fixed size)."""
        network = self.network_camera(camera, settings)
        multiple = self.model.config.size_multiple
        return -(-network.height // multiple) * multiple, -(-network.width // multiple) * multiple

    def depth_planes(self, camera: StereoCamera, settings: DepthSettings | None = None) -> torch.Tensor:
        """(1, D) plane depths for ``camera`` (the network's), from the settings' range and count."""
        settings = settings or self.settings
        focal_baseline = torch.tensor([camera.focal_baseline], dtype=torch.float32, device=self.device)
        return make_depth_planes(settings.min_depth, settings.max_depth, settings.num_planes,
                                 sampling=self.model.config.plane_sampling, focal_baseline=focal_baseline)

    def guidance_mode(self, post: PostProcessing | None = None) -> str:
        """The guidance in force: ``auto`` is ``sgbm`` for a guided checkpoint, ``none`` otherwise."""
        mode = (post or self.settings.post).guidance
        if mode == 'auto':
            return 'sgbm' if getattr(self.model, 'guided', False) else 'none'
        return mode

    def make_hints(self, left: npt.NDArray[np.generic], right: npt.NDArray[np.generic],
                   camera: StereoCamera, settings: DepthSettings | None = None) -> Hints:
        """The estimator's own hints for a pair (``guidance: sgbm``), at ``camera``'s resolution."""
        settings = settings or self.settings
        pair: list[npt.NDArray[np.uint8]] = [
            image.astype(np.uint8, copy=False) if image.dtype == np.uint8 else
            np.clip(as_rgb_float(image) * 255.0 + 0.5, 0, 255).astype(np.uint8) for image in (left, right)]
        return sgbm_hints(pair[0], pair[1], camera, min_depth=settings.min_depth, max_depth=settings.max_depth,
                          scale=settings.post.hint_scale, smoothing=settings.post.hint_smoothing,
                          full_size_disparities=settings.post.hint_full_size_disparities,
                          phases=settings.post.hint_phases)

    def predict(self, left: npt.NDArray[np.generic], right: npt.NDArray[np.generic],
                camera: StereoCamera, hints: Hints | npt.ArrayLike | None = None) -> DepthResult:
        """Depth of the left image. left/right: (H, W, 3) RGB or (H, W) mono, same size as camera.

        ``hints``: depth hints registered to the left image, as ``Hints`` (e.g.
        ``ddl_core.guidance.depth_hints`` of a LiDAR) or an (H, W) depth array in metres (NaN, inf or
        <= 0 where there is none; taken as ``depth_hints`` would); without them, ``guidance: sgbm``
        makes its own; ``sgbm+topic`` makes its own and takes the given ones where they have a hint.
        """
        settings = self.settings          # read once: a swap mid-frame takes effect from the next frame
        threads = self._set_threads(settings)
        # Not while the format alternates once the threads are chosen: one thing measured at a time.
        measured = self.threads.chosen is None or self.formats.chosen is not None
        started = time.perf_counter()
        result = self._predict(left, right, camera, hints, settings)
        if measured:
            self.threads.record(threads, time.perf_counter() - started)
        return result

    def _predict(self, left: npt.NDArray[np.generic], right: npt.NDArray[np.generic], camera: StereoCamera,
                 hints: Hints | npt.ArrayLike | None, settings: DepthSettings) -> DepthResult:
        post = settings.post
        left_arr, right_arr = _checked_pair(left, right, camera)
        if hints is not None and not isinstance(hints, Hints):
            shape = np.shape(hints) if isinstance(hints, (np.ndarray, list, tuple)) else None
            if shape is None or len(shape) != 2:
                raise TypeError(f'hints must be Hints (ddl_core.guidance.depth_hints) or an (H, W) depth array, '
                                f'got {type(hints).__name__}' + ('' if shape is None else f' of shape {shape}'))
            hints = depth_hints(hints)
        if hints is not None and hints.depth.shape != left_arr.shape[:2]:
            raise ValueError(f'hints are {hints.depth.shape[1]}x{hints.depth.shape[0]}, the images '
                             f'{left_arr.shape[1]}x{left_arr.shape[0]}')
        mode = self.guidance_mode(post)
        # A topic's hints (a LiDAR's) are also completed along surfaces after the network (post step 6).
        sparse = hints if mode in ('topic', 'sgbm+topic') else None
        if mode == 'sgbm' and hints is None:
            hints = self.make_hints(left_arr, right_arr, camera, settings)
        elif mode == 'sgbm+topic':
            own = self.make_hints(left_arr, right_arr, camera, settings)
            hints = own if hints is None else merge_hints(hints, own)
        net_camera = self.network_camera(camera, settings)
        net_hints = None if hints is None else hints.resized(net_camera.width, net_camera.height)
        rgb_pair = [as_rgb_float(image) for image in (left_arr, right_arr)]     # once: also the post's input
        images = [_network_image(image, camera, net_camera) for image in rgb_pair]
        (depth, scale, confidence, coarse), trust = self._run_network(images, net_camera, settings, net_hints)
        if settings.output_resolution == 'input' and net_camera is not camera:
            # Maps to the input's size first (nearest: no depth mixed across edges), so the
            # post-processing sees the images and the hints at their own resolution: a full-size
            # SGBM match keeps its precision however small the network's input.
            out_size = (camera.width, camera.height)
            depth, scale, confidence, coarse = (cv2.resize(m, out_size, interpolation=cv2.INTER_NEAREST)
                                                for m in (depth, scale, confidence, coarse))
            if trust is not None:
                trust = cv2.resize(trust, out_size, interpolation=cv2.INTER_NEAREST)
            left_rgb, right_rgb = rgb_pair
            out_camera = camera
        else:
            # The post-processing looks at the network's input (after input_scale), like the maps.
            left_rgb, right_rgb = (image.permute(1, 2, 0).numpy() for image in images)
            out_camera, hints = net_camera, net_hints
            sparse = None if sparse is None else sparse.scattered(net_camera.width, net_camera.height)
        done = post.apply(depth, scale, left_rgb, right_rgb, out_camera, min_depth=settings.min_depth,
                          max_depth=settings.max_depth, hints=hints, trust=trust, sparse=sparse)
        depth, scale, filled, hinted = done.depth, done.scale_uncertainty, done.filled, done.hinted
        return DepthResult(depth=depth.astype(np.float32), scale_uncertainty=scale.astype(np.float32),
                           confidence=confidence.astype(np.float32),
                           coarse_depth=coarse.astype(np.float32), camera=out_camera, filled=filled,
                           min_depth=settings.min_depth, max_depth=settings.max_depth,
                           num_planes=settings.num_planes,
                           hint_density=0.0 if hints is None else hints.density, hinted=hinted,
                           classical=done.classical, completed=done.completed, hint_outliers=done.hint_outliers)

    def _run_network(self, images: list[torch.Tensor], camera: StereoCamera, settings: DepthSettings,
                     hints: Hints | None = None) -> tuple[list[npt.NDArray[Any]], npt.NDArray[Any] | None]:
        """(depth, SU, confidence, coarse depth) maps of the network for (3, h, w) images of ``camera``
        (and hints of that size, for a guided network), and the hints' trust (guided, else None)."""
        batch = torch.stack(images).to(self.device)                # (2, 3, h, w)
        height, width = batch.shape[-2:]
        if self.fixed_input_size is None:
            multiple = self.model.config.size_multiple   # inputs padded to it (right/bottom)
            pad_h, pad_w = (-height) % multiple, (-width) % multiple
        else:
            pad_h, pad_w = self.fixed_input_size[0] - height, self.fixed_input_size[1] - width
            if pad_h < 0 or pad_w < 0:
                raise ValueError(f'network input {width}x{height} is larger than the ONNX model\'s '
                                 f'{self.fixed_input_size[1]}x{self.fixed_input_size[0]}')
        # Pad right/bottom only, so pixel coordinates (and cx, cy) are unchanged.
        batch = F.pad(batch, (0, pad_w, 0, pad_h), mode='replicate')
        # While the threads are measured the format is held at the first candidate, untimed (a
        # fixed count is chosen from the start).
        threads_settled = self.threads.chosen is not None
        memory_format = self.formats.next() if threads_settled else self.formats.held()
        network = self.model if memory_format == 'channels_last' or self._contiguous_model is None \
            else self._contiguous_model
        batch = batch.contiguous(memory_format=torch.channels_last if memory_format == 'channels_last'
                                 else torch.contiguous_format)
        focal_baseline = torch.tensor([camera.focal_baseline], dtype=torch.float32, device=self.device)
        cx_offset = torch.tensor([camera.cx_offset], dtype=torch.float32, device=self.device)
        guided = hints is not None and bool(getattr(self.model, 'guided', False))
        hint_inputs: tuple[torch.Tensor, ...] = ()
        if guided and hints is not None:
            hint_inputs = tuple(F.pad(torch.from_numpy(m)[None, None], (0, pad_w, 0, pad_h), value=fill).to(self.device)
                                for m, fill in ((hints.depth, float('nan')), (hints.confidence, 0.0)))
        trust: npt.NDArray[Any] | None = None
        with torch.inference_mode():
            started = time.perf_counter()
            out = network(batch[0:1], batch[1:2], focal_baseline, cx_offset,
                          self.depth_planes(camera, settings), *hint_inputs)
            if threads_settled:
                self.formats.record(memory_format, time.perf_counter() - started)
            if self.formats.chosen == 'channels_last':
                self._contiguous_model = None          # auto settled: the NCHW copy is not needed
            if hint_inputs and (not isinstance(self.model, DDLNet) or self.model.trust is not None):
                if settings.post.hint_trust > 0:
                    if not isinstance(self.model, DDLNet):
                        raise ValueError('hint_trust > 0 needs the trust head, which an ONNX export does not have: '
                                         'use hint_trust 0 (every hint kept) or the PyTorch checkpoint')
                    trust = self.model.hint_trust(batch[0:1], out, hint_inputs[0], hint_inputs[1],
                                                  focal_baseline)[0, 0, :height, :width].float().cpu().numpy()
                else:      # every hint is kept: the head's verdict is not needed (saves its full-size convs)
                    trust = np.ones((height, width), np.float32)
        maps = [tensor[0, :height, :width].float().cpu().numpy()
                for tensor in (out.depth, out.scale_uncertainty, out.confidence, out.coarse_depth)]
        return maps, trust


def _checked_pair(left: npt.NDArray[np.generic], right: npt.NDArray[np.generic],
                  camera: StereoCamera) -> tuple[npt.NDArray[Any], npt.NDArray[Any]]:
    left_arr, right_arr = np.asarray(left), np.asarray(right)
    if left_arr.shape != right_arr.shape:
        raise ValueError(f'left {left_arr.shape} and right {right_arr.shape} images differ in size')
    if left_arr.ndim not in (2, 3) or (left_arr.ndim == 3 and left_arr.shape[2] != 3):
        raise ValueError(f'images must be (H, W) or (H, W, 3), got {left_arr.shape}')
    if left_arr.shape[:2] != (camera.height, camera.width):
        raise ValueError(f'image size {left_arr.shape[1]}x{left_arr.shape[0]} does not match '
                         f'the camera ({camera.width}x{camera.height})')
    return left_arr, right_arr


def _network_image(rgb: npt.NDArray[np.float32], camera: StereoCamera, net_camera: StereoCamera) -> torch.Tensor:
    """(3, h, w) float RGB in [0, 1] at the network camera's size, from ``as_rgb_float``'s (H, W, 3)."""
    size = (net_camera.width, net_camera.height)
    if size != (camera.width, camera.height):
        shrink = size[0] < camera.width
        rgb = np.asarray(cv2.resize(rgb, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR), np.float32)
    return torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)
