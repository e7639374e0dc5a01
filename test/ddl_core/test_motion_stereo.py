from __future__ import annotations

import numpy as np
import pytest

from ddl_core.data.synthetic import NOISE, Scene, render_pair
from ddl_core.errors import ConfigError
from ddl_core.geometry import StereoCamera
from ddl_core.motion_stereo import MotionStereo, MotionStereoConfig, match_past_view
from ddl_core.temporal import Motion

CAMERA = StereoCamera(fx=400.0, fy=400.0, cx_left=200.0, cx_right=200.0, cy=120.0, baseline=0.5, width=400,
                      height=240)
WALL = 50.0      # m: a textured wall this far from the camera's last position


def _wall_scene() -> Scene:
    scene = Scene()
    scene.add_rect((0.0, 0.0, WALL), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-60.0, 60.0, -40.0, 40.0), kind=NOISE,
                   colour=(0.6, 0.5, 0.4), scale=1.5, seed=11)
    return scene


def _yaw(degrees: float) -> np.ndarray:
    angle = np.radians(degrees)
    return np.array([[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]])


def _view(z: float, rotation: np.ndarray | None = None) -> np.ndarray:
    """The left image with the camera at (0, 0, z) looking along +z at the wall (turned by ``rotation``)."""
    return render_pair(_wall_scene(), CAMERA, position=(0.0, 0.0, z), rotation=rotation, noise_std=1.0,
                       seed=int(abs(z) * 10) + 1).left


def test_a_wall_is_found_at_its_depth_from_a_view_behind() -> None:
    current, past = _view(0.0), _view(-8.0)          # the past camera 8 m behind
    found = match_past_view(current, past, CAMERA, Motion(translation=np.array([0.0, 0.0, -8.0])))
    assert found is not None and found.travel == pytest.approx(8.0)
    answered = np.isfinite(found.depth)
    assert answered.mean() > 0.5
    error = np.abs(found.depth[answered] - WALL)
    assert np.median(error) < 0.01 * WALL and np.percentile(error, 90) < 0.05 * WALL
    # The equivalent baseline is r T / f: none at the focus of expansion, 8 * 200 / 400 = 4 m at the
    # left and right image edges' middle.
    assert found.equivalent_baseline[120, 200] == pytest.approx(0.0, abs=1e-6)
    assert found.equivalent_baseline[120, 0] == pytest.approx(4.0, rel=1e-3)
    # The sigma falls with the baseline: far from the focus of expansion it is smaller.
    ring = np.hypot(*np.mgrid[0:240, 0:400] - np.array([120, 200])[:, None, None])
    inner = answered & (ring > 20) & (ring < 40)
    outer = answered & (ring > 150)
    assert np.median(found.sigma[outer]) < 0.5 * np.median(found.sigma[inner])


def test_a_turned_past_view_is_derotated() -> None:
    # The past camera 8 m behind and turned 2 degrees: without the derotation nothing would match.
    turn = _yaw(2.0)
    current, past = _view(0.0), _view(-8.0, rotation=turn)
    relative = Motion.between(_pose(turn, -8.0), _pose(np.eye(3), 0.0))
    found = match_past_view(current, past, CAMERA, relative)
    assert found is not None
    answered = np.isfinite(found.depth)
    assert answered.mean() > 0.4
    assert np.median(np.abs(found.depth[answered] - WALL)) < 0.015 * WALL
    # Ignoring the rotation breaks it (the rows no longer hold one epipolar line each).
    plain = match_past_view(current, past, CAMERA, Motion(translation=relative.translation))
    assert plain is not None
    wrong = np.isfinite(plain.depth)
    assert not wrong.any() or np.median(np.abs(plain.depth[wrong] - WALL)) > 3 * np.median(
        np.abs(found.depth[answered] - WALL))


def _pose(rotation: np.ndarray, z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3], pose[2, 3] = rotation, z
    return pose


def test_no_view_without_forward_travel() -> None:
    image = _view(0.0)
    for motion in (Motion(), Motion(rotation=_yaw(5.0)), Motion(translation=np.array([0.0, 0.0, 3.0])),
                   Motion(translation=np.array([4.0, 0.0, -0.5]))):
        assert match_past_view(image, image, CAMERA, motion) is None


def _drive(positions: list[float], stereo_error: float, *, config: MotionStereoConfig | None = None,
           sigma: float = 2.0) -> tuple[MotionStereo, list]:
    """A camera driving through ``positions`` (z, m) towards the wall, stereo off by ``stereo_error`` m."""
    motion_stereo = MotionStereo(config or MotionStereoConfig())
    results = []
    previous = None
    for z in positions:
        depth = np.full((CAMERA.height, CAMERA.width), WALL - z + stereo_error, np.float32)
        motion = None if previous is None else Motion(translation=np.array([0.0, 0.0, previous - z]))
        results.append(motion_stereo.update(_view(z), CAMERA, motion, depth=depth,
                                            sigma=np.full(depth.shape, sigma, np.float32)))
        previous = z
    return motion_stereo, results


@pytest.mark.parametrize('refine_views', [False, True])
def test_far_depth_moves_towards_the_truth_where_motion_and_stereo_agree(refine_views: bool) -> None:
    _, results = _drive([0.0, 2.0, 4.0, 6.0, 8.0], stereo_error=1.5,
                        config=MotionStereoConfig(refine_views=refine_views))
    last = results[-1]
    truth = WALL - 8.0
    assert last.views == (8.0, 4.0)
    improved = last.improved
    assert improved.mean() > 0.4
    # The fused depth is nearer the truth than stereo's 1.5 m error, and its sigma is smaller.
    assert np.median(np.abs(last.depth[improved] - truth)) < 0.75
    assert np.all(last.sigma[improved] < 2.0)
    assert np.array_equal(last.depth[~improved], np.full((~improved).sum(), truth + 1.5, np.float32))
    assert not results[0].improved.any() and results[0].views == ()


def test_stereo_is_kept_where_motion_disagrees_and_near_depth_is_untouched() -> None:
    # Stereo 10 m off with a tight sigma: where motion is precise (B_eq >= 2 m, 100 px or more from
    # the focus of expansion) it disagrees beyond the gate and stereo stays. Nearer the focus of
    # expansion motion's sigma is wide: fused there, it hardly moves stereo's depth.
    _, results = _drive([0.0, 2.0, 4.0, 6.0, 8.0], stereo_error=-10.0, sigma=0.3)
    last = results[-1]
    precise = np.hypot(*np.mgrid[0:240, 0:400] - np.array([120, 200])[:, None, None]) > 100
    assert (last.matched & precise).sum() > 0.2 * precise.sum()
    assert not (last.improved & precise).any()
    assert np.all(last.depth[precise] == np.float32(WALL - 8.0 - 10.0))
    assert np.all(np.abs(last.depth - np.float32(WALL - 8.0 - 10.0)) < 1.0)
    # Stereo nearer than min_depth: motion is not even matched there.
    near = MotionStereoConfig(min_depth=45.0)
    _, results = _drive([0.0, 2.0, 4.0, 6.0, 8.0], stereo_error=1.5, config=near)
    assert not results[-1].matched.any() and not results[-1].improved.any()


def test_a_still_camera_is_stereo_alone_and_the_history_is_bounded() -> None:
    motion_stereo, results = _drive([0.0] * 5, stereo_error=1.5)
    assert all(not result.improved.any() and result.views == () for result in results)
    assert np.all(results[-1].depth == np.float32(WALL + 1.5))
    config = MotionStereoConfig(max_frames=3)
    motion_stereo, _ = _drive([0.0, 1.0, 2.0, 3.0, 4.0], stereo_error=0.0, config=config)
    assert motion_stereo.frames == 2 and motion_stereo.memory_bytes == 2 * CAMERA.width * CAMERA.height * 3
    # No motion known: the history restarts.
    depth = np.full((CAMERA.height, CAMERA.width), 40.0, np.float32)
    result = motion_stereo.update(_view(5.0), CAMERA, None, depth=depth, sigma=depth * 0.05)
    assert motion_stereo.frames == 1 and not result.improved.any()


def test_the_config_is_validated() -> None:
    for bad in ({'max_frames': 1}, {'gate': 0.0}, {'block_size': 4}, {'second_view': 1.0}, {'search_far': 10.0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            MotionStereoConfig(**bad)       # type: ignore[arg-type]


def _near_wall_view(z: float) -> tuple[np.ndarray, np.ndarray]:
    """(left image, depth) with the camera at (0, 0, z) before a textured wall 12 m ahead of z = 0."""
    scene = Scene()
    scene.add_rect((0.0, 0.0, 12.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-30.0, 30.0, -20.0, 20.0), kind=NOISE,
                   colour=(0.5, 0.6, 0.4), scale=0.8, seed=5)
    sample = render_pair(scene, CAMERA, position=(0.0, 0.0, z), noise_std=1.0, seed=int(abs(z) * 10) + 3)
    return sample.left, sample.depth


def test_refine_motion_corrects_a_wrong_odometry_and_keeps_a_right_one() -> None:
    from ddl_core.motion_stereo import _rotation_degrees, refine_motion
    past, _ = _near_wall_view(0.0)
    current, depth = _near_wall_view(1.0)
    truth = Motion(translation=np.array([0.0, 0.0, -1.0]))
    # Odometry 0.3 degrees off in yaw and 3 cm off sideways: the fit is within 0.05 degrees and 1 cm.
    wrong = Motion(rotation=_yaw(0.3), translation=np.array([0.03, 0.0, -1.0]))
    fitted = refine_motion(current, past, CAMERA, wrong, depth)
    assert fitted.refined and fitted.motion is not None and fitted.residual < 0.5
    assert _rotation_degrees(fitted.motion.rotation @ truth.rotation.T) < 0.05
    assert np.linalg.norm(fitted.motion.translation - truth.translation) < 0.01
    # The right motion is confirmed and kept as it is.
    kept = refine_motion(current, past, CAMERA, truth, depth)
    assert not kept.refined and kept.motion is truth and kept.reason == ''
    # One 3 degrees off is contradicted by the images (the fit is too far from it): no motion.
    contradicted = refine_motion(current, past, CAMERA, Motion(rotation=_yaw(3.0), translation=truth.translation),
                                 depth)
    assert contradicted.motion is None and contradicted.reason
    # Without corners within refine_max_depth it cannot check: the motion given, said so.
    unchecked = refine_motion(current, past, CAMERA, wrong, depth + 100.0)
    assert unchecked.motion is wrong and not unchecked.refined and 'not checked' in unchecked.reason
