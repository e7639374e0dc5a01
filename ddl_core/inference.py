"""DepthEstimator: numpy stereo pair + StereoCamera in, metric depth out."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F

from ddl_core.consistency import photometric_error
from ddl_core.fill import background_fill
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import GUIDANCE_MODES, Hints, fuse_hints, sgbm_hints
from ddl_core.model import DDLNet, DepthNetwork
from ddl_core.model.fusion import optimise_for_inference
from ddl_core.model.planes import make_depth_planes
from ddl_core.subpixel import refine_depth
from ddl_core.texture import textureless_mask

__all__ = ['NODE_DEFAULTS', 'PRECISE_SUBPIXEL_RADIUS', 'DepthEstimator', 'DepthResult', 'no_estimate_mask']

FloatMap = npt.NDArray[np.float32]

#: The per-pixel tests ``stereo_depth_node`` (and its YAML) defaults to; the estimator's own
#: defaults leave them off. docs/history.md "No phantom obstacles" says why.
NODE_DEFAULTS: dict[str, float] = {'min_texture': 0.15, 'texture_margin': 5, 'texture_noise_ratio': 0.13}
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
    #: The share of pixels that had a hint (0 without guidance), and where a hint's value was kept
    #: (the network agreed with it; their SU is the hint's precision), or None without hints.
    hint_density: float = 0.0
    hinted: npt.NDArray[np.bool_] | None = None


def _as_rgb_float(image: npt.NDArray[np.generic]) -> npt.NDArray[np.float32]:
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


class DepthEstimator:
    """Runs DDL-Net on rectified pairs of any size.

    ``input_scale`` resizes both images (and the camera, exactly) before the network; maps come back
    at the input resolution (``output_resolution='input'``, nearest-neighbour so no depth is mixed
    across edges) or at the network's. ``min_depth``/``max_depth``/``num_planes`` override the
    checkpoint's cost-volume defaults. ``compile=True`` wraps the network in ``torch.compile``.
    ``fill_holes=True`` gives a dense map: pixels without an estimate take the KITTI background
    fill (``ddl_core.fill``), are marked in ``DepthResult.filled`` and get an infinite SU.
    ``min_texture`` (grey levels, see ``ddl_core.texture``) leaves no estimate where the left image
    has almost no horizontal detail (plain sky, blank walls) and ``texture_margin`` pixels around
    it, with an infinite SU; ``texture_noise_ratio`` raises the threshold to that multiple of the
    image's own noise sigma where that is higher (a noisier camera). ``max_photometric_error``
    (grey levels, ``ddl_core.consistency``) leaves none where the right image warped by the depth
    does not match the left (bad matches, occlusions), also with an infinite SU.
    ``subpixel_radius`` (px, 0 = off) refines the network's depth by matching at the network
    input's full resolution within that many pixels of its disparity (``ddl_core.subpixel``),
    before those tests. ``guidance`` says where depth hints come from: ``none``; ``sgbm``
    (``ddl_core.guidance.sgbm_hints`` on the same pair, matched at ``hint_scale`` of the size);
    ``topic`` (only those passed to ``predict``). A guided checkpoint takes them into its planes
    and publishes a hint's own value where its trust head prefers the hint to its own depth; an
    unguided one keeps a hint's value where its disparity is within ``hint_agreement`` px of the
    hint's (0 = never).
    """

    def __init__(self, model: DepthNetwork, *, device: str | torch.device = 'cpu',
                 num_threads: int | None = None, input_scale: float = 1.0,
                 min_depth: float | None = None, max_depth: float | None = None,
                 num_planes: int | None = None,
                 output_resolution: Literal['input', 'network'] = 'input',
                 max_scale_uncertainty: float | None = None, compile: bool = False,
                 fill_holes: bool = False, min_texture: float | None = None, texture_margin: int = 3,
                 texture_noise_ratio: float = 0.0,
                 max_photometric_error: float | None = None, subpixel_radius: int = 0,
                 guidance: str = 'none', hint_scale: float = 0.5, hint_agreement: float = 1.0):
        config = model.config
        self.min_depth = float(config.min_depth if min_depth is None else min_depth)
        self.max_depth = float(config.max_depth if max_depth is None else max_depth)
        self.num_planes = int(config.num_planes if num_planes is None else num_planes)
        if not 0 < self.min_depth < self.max_depth:
            raise ValueError(f'need 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}')
        if self.num_planes < 2:
            raise ValueError(f'num_planes must be >= 2, got {self.num_planes}')
        if not (0 < input_scale <= 4):
            raise ValueError(f'input_scale must be in (0, 4], got {input_scale}')
        if subpixel_radius < 0:
            raise ValueError(f'subpixel_radius must be >= 0 (0 = off), got {subpixel_radius}')
        if guidance not in GUIDANCE_MODES:
            raise ValueError(f'guidance must be one of {", ".join(GUIDANCE_MODES)}, got {guidance!r}')
        if not 0 < hint_scale <= 1:
            raise ValueError(f'hint_scale must be in (0, 1], got {hint_scale}')
        if hint_agreement < 0:
            raise ValueError(f'hint_agreement must be >= 0 px (0 = never keep a hint), got {hint_agreement}')
        if output_resolution not in ('input', 'network'):
            raise ValueError(f"output_resolution must be 'input' or 'network', got {output_resolution!r}")
        if num_threads is not None:
            if num_threads < 1:
                raise ValueError(f'num_threads must be >= 1, got {num_threads}')
            torch.set_num_threads(num_threads)
        self.device = torch.device(device)
        self.model: DepthNetwork
        if isinstance(model, DDLNet):
            # BatchNorm folded into the convolutions: the same function, fewer passes over memory.
            self.model = optimise_for_inference(model).to(self.device)
            if compile:
                # Opt-in: the first call per input size compiles (tens of seconds on a CPU).
                self.model = torch.compile(self.model, dynamic=False)  # type: ignore[assignment]
        else:
            self.model = model
        #: An exported ONNX graph has one input size; inputs are padded up to it.
        self.fixed_input_size: tuple[int, int] | None = getattr(model, 'input_size', None)
        self.input_scale = float(input_scale)
        self.output_resolution = output_resolution
        self.max_scale_uncertainty = max_scale_uncertainty
        self.fill_holes = fill_holes
        self.min_texture = min_texture
        self.texture_margin = int(texture_margin)
        self.texture_noise_ratio = float(texture_noise_ratio)
        self.max_photometric_error = max_photometric_error
        self.subpixel_radius = int(subpixel_radius)
        self.guidance = guidance
        self.hint_scale = float(hint_scale)
        self.hint_agreement = float(hint_agreement)

    @classmethod
    def from_checkpoint(cls, path: str | Path, *, device: str | torch.device = 'cpu',
                        **options: object) -> DepthEstimator:
        from ddl_core.checkpoint import load_checkpoint
        model, _ = load_checkpoint(path, device=device)
        return cls(model, device=device, **options)  # type: ignore[arg-type]

    @classmethod
    def from_onnx(cls, path: str | Path, *, num_threads: int | None = None,
                  **options: object) -> DepthEstimator:
        """Run an exported model (``ddl-export``) with onnxruntime on the CPU."""
        from ddl_core.onnx_backend import OnnxDDLNet  # onnxruntime is optional
        return cls(OnnxDDLNet(path, num_threads=num_threads), **options)  # type: ignore[arg-type]

    def load_weights(self, model: DDLNet) -> None:
        """Run ``model``'s current weights from the next ``predict`` on (e.g. after adapting it);
        the swap is one assignment, so a predict in flight finishes with the old weights."""
        if not isinstance(self.model, DDLNet):
            raise ValueError('load_weights needs a PyTorch estimator, not an ONNX one')
        self.model = optimise_for_inference(model).to(self.device)

    def network_camera(self, camera: StereoCamera) -> StereoCamera:
        """The camera of the images the network sees (after ``input_scale``)."""
        if self.input_scale == 1.0:
            return camera
        multiple = self.model.config.size_multiple
        width = max(multiple, int(round(camera.width * self.input_scale)))
        height = max(multiple, int(round(camera.height * self.input_scale)))
        return camera.resized(width, height)

    def depth_planes(self, camera: StereoCamera) -> torch.Tensor:
        """(1, D) plane depths for ``camera`` (the network's), from the estimator's range and count."""
        focal_baseline = torch.tensor([camera.focal_baseline], dtype=torch.float32, device=self.device)
        return make_depth_planes(self.min_depth, self.max_depth, self.num_planes,
                                 sampling=self.model.config.plane_sampling, focal_baseline=focal_baseline)

    def make_hints(self, left: npt.NDArray[np.generic], right: npt.NDArray[np.generic],
                   camera: StereoCamera) -> Hints:
        """The estimator's own hints for a pair (``guidance: sgbm``), at ``camera``'s resolution."""
        pair: list[npt.NDArray[np.uint8]] = [
            image.astype(np.uint8, copy=False) if image.dtype == np.uint8 else
            np.clip(_as_rgb_float(image) * 255.0 + 0.5, 0, 255).astype(np.uint8) for image in (left, right)]
        return sgbm_hints(pair[0], pair[1], camera, min_depth=self.min_depth, max_depth=self.max_depth,
                          scale=self.hint_scale)

    def predict(self, left: npt.NDArray[np.generic], right: npt.NDArray[np.generic],
                camera: StereoCamera, hints: Hints | None = None) -> DepthResult:
        """Depth of the left image. left/right: (H, W, 3) RGB or (H, W) mono, same size as camera.

        ``hints``: depth hints registered to the left image (e.g. ``ddl_core.guidance.depth_hints``
        of a LiDAR); without them, ``guidance: sgbm`` makes its own.
        """
        left_arr, right_arr = _checked_pair(left, right, camera)
        if hints is not None and hints.depth.shape != left_arr.shape[:2]:
            raise ValueError(f'hints are {hints.depth.shape[1]}x{hints.depth.shape[0]}, the images '
                             f'{left_arr.shape[1]}x{left_arr.shape[0]}')
        if hints is None and self.guidance == 'sgbm':
            hints = self.make_hints(left_arr, right_arr, camera)
        net_camera = self.network_camera(camera)
        if hints is not None:
            hints = hints.resized(net_camera.width, net_camera.height)
        images = [_network_image(image, camera, net_camera) for image in (left_arr, right_arr)]
        (depth, scale, confidence, coarse), trust = self._run_network(images, net_camera, hints)
        unknown: npt.NDArray[np.bool_] | None = None
        # The tests look at the network's input (after input_scale), like the maps: (h, w, 3) views.
        left_rgb, right_rgb = (image.permute(1, 2, 0).numpy() for image in images)
        if self.subpixel_radius:
            depth = refine_depth(left_rgb, right_rgb, depth, net_camera, radius=self.subpixel_radius).depth
        hinted: npt.NDArray[np.bool_] | None = None
        if hints is not None and trust is not None:
            # The guided network's own verdict: the hint where it trusts it more than itself.
            hinted = hints.valid & (trust > 0.5)
            depth = np.where(hinted, hints.depth, depth).astype(np.float32)
            scale = np.where(hinted, hints.sigma, scale).astype(np.float32)
        elif hints is not None and self.hint_agreement > 0:
            depth, scale, hinted = fuse_hints(depth, scale, hints, net_camera, agreement=self.hint_agreement)
        if self.min_texture:
            unknown = textureless_mask(left_rgb, min_texture=self.min_texture,
                                       margin=self.texture_margin, noise_ratio=self.texture_noise_ratio)
        if self.max_photometric_error:
            inconsistent = photometric_error(left_rgb, right_rgb, depth, net_camera) > self.max_photometric_error
            unknown = inconsistent if unknown is None else unknown | inconsistent
        invalid = no_estimate_mask(depth, scale, net_camera, min_depth=self.min_depth, max_depth=self.max_depth,
                                   max_scale_uncertainty=self.max_scale_uncertainty, unknown=unknown)
        depth = np.where(invalid, np.float32(np.nan), depth).astype(np.float32)
        if unknown is not None:       # unknown: an infinite uncertainty, not the network's
            scale = np.where(unknown, np.float32(np.inf), scale)
        filled: npt.NDArray[np.bool_] | None = None
        if self.fill_holes:
            depth, filled = background_fill(depth)
            scale = np.where(filled, np.float32(np.inf), scale)
        out_camera = net_camera
        if self.output_resolution == 'input' and net_camera is not camera:
            out_size = (camera.width, camera.height)
            depth, scale, confidence, coarse = (
                cv2.resize(m, out_size, interpolation=cv2.INTER_NEAREST)
                for m in (depth, scale, confidence, coarse))
            if filled is not None:
                filled = cv2.resize(filled.astype(np.uint8), out_size, interpolation=cv2.INTER_NEAREST) > 0
            if hinted is not None:
                hinted = cv2.resize(hinted.astype(np.uint8), out_size, interpolation=cv2.INTER_NEAREST) > 0
            out_camera = camera
        if hinted is not None:
            hinted &= np.isfinite(depth)
        return DepthResult(depth=depth.astype(np.float32), scale_uncertainty=scale.astype(np.float32),
                           confidence=confidence.astype(np.float32),
                           coarse_depth=coarse.astype(np.float32), camera=out_camera, filled=filled,
                           min_depth=self.min_depth, max_depth=self.max_depth, num_planes=self.num_planes,
                           hint_density=0.0 if hints is None else hints.density, hinted=hinted)

    def _run_network(self, images: list[torch.Tensor], camera: StereoCamera,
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
        batch = batch.contiguous(memory_format=torch.channels_last)
        focal_baseline = torch.tensor([camera.focal_baseline], dtype=torch.float32, device=self.device)
        cx_offset = torch.tensor([camera.cx_offset], dtype=torch.float32, device=self.device)
        guided = hints is not None and isinstance(self.model, DDLNet) and self.model.guided
        hint_inputs: tuple[torch.Tensor, ...] = ()
        if guided and hints is not None:
            hint_inputs = tuple(F.pad(torch.from_numpy(m)[None, None], (0, pad_w, 0, pad_h), value=fill).to(self.device)
                                for m, fill in ((hints.depth, float('nan')), (hints.confidence, 0.0)))
        trust: npt.NDArray[Any] | None = None
        with torch.inference_mode():
            out = self.model(batch[0:1], batch[1:2], focal_baseline, cx_offset, self.depth_planes(camera),
                             *hint_inputs)
            if hint_inputs and isinstance(self.model, DDLNet) and self.model.trust is not None:
                trust = self.model.hint_trust(batch[0:1], out, hint_inputs[0], hint_inputs[1],
                                              focal_baseline)[0, 0, :height, :width].float().cpu().numpy()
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


def _network_image(image: npt.NDArray[Any], camera: StereoCamera, net_camera: StereoCamera) -> torch.Tensor:
    """(3, h, w) float RGB in [0, 1] at the network camera's size."""
    rgb: npt.NDArray[Any] = _as_rgb_float(image)
    size = (net_camera.width, net_camera.height)
    if size != (camera.width, camera.height):
        shrink = size[0] < camera.width
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)


def no_estimate_mask(depth: FloatMap, scale_uncertainty: FloatMap, camera: StereoCamera, *,
                     min_depth: float, max_depth: float, max_scale_uncertainty: float | None = None,
                     unknown: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.bool_]:
    """True where the network's depth is no estimate (published as NaN, REP 117):

    * not finite;
    * its match would lie left of the right image (x - d < 0, d = fB / Z + cx offset);
    * saturated at either end of [min_depth, max_depth] (the truth is there or beyond: unknown);
    * scale uncertainty above ``max_scale_uncertainty`` (m), when given;
    * ``unknown`` (the texture and consistency tests' verdict), when given.
    """
    invalid = ~np.isfinite(depth)
    columns = np.arange(depth.shape[1], dtype=np.float32)[None, :]
    with np.errstate(invalid='ignore'):
        invalid |= columns - camera.depth_to_disparity(depth) < 0
        span = max_depth - min_depth
        invalid |= (depth <= min_depth + 1e-4 * span) | (depth >= max_depth - 1e-4 * span)
        if max_scale_uncertainty is not None:
            invalid |= scale_uncertainty > max_scale_uncertainty
    if unknown is not None:
        invalid |= unknown
    return invalid
