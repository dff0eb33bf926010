"""Camera-to-camera calibration: intrinsics, distortion and the stereo extrinsic from checkerboard pairs.

Zhang's method through OpenCV: ``cv2.calibrateCamera`` per camera (closed-form start
from the board homographies, then Levenberg-Marquardt over intrinsics, the five
distortion coefficients and every view's board pose), then ``cv2.stereoCalibrate`` over
the pairs seen by both cameras, starting from those intrinsics and refining everything
together with the right-from-left transform. Before solving, the capture is checked:
enough views with the whole board in both images, and board orientations spread about
both axes (:mod:`.conditioning`); a capture that fails gets a :class:`CalibrationError`
saying what to do, never a wrong answer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module

from .board import BoardSpec
from .conditioning import MIN_SPREAD_DEG, board_normals, conditioning_problem, orientation_spread
from .detect import canonical_order, find_corners, match_order
from .errors import CalibrationError
from .lens import Lens, StereoRig

cv2 = lazy_module("cv2")

FloatArray = NDArray[np.float64]

MIN_VIEWS = 6  # pairs with the whole board in both images (Zhang: 3 at least; distortion wants more)
OUTLIER_PX = 1.0  # a corner this far from where the calibrated camera puts it is a false detection
CRITERIA = (3, 200, 1e-12)  # cv2.TERM_CRITERIA_COUNT | EPS, iterations, change


@dataclass(frozen=True)
class ViewCorners:
    """The corners found in one pair (None in an image where the whole board was not found)."""

    left: FloatArray | None
    right: FloatArray | None

    @property
    def both(self) -> bool:
        return self.left is not None and self.right is not None


@dataclass(frozen=True)
class StereoCalibration:
    """The calibrated pair and how well it fits."""

    rig: StereoRig
    rms_px: float  # stereoCalibrate's RMS reprojection error over both cameras and every used view
    left_rms_px: float  # calibrateCamera's, each camera on its own
    right_rms_px: float
    view_rms_px: tuple[tuple[float, float], ...]  # (left, right) per used view
    used_views: tuple[int, ...]  # indices into the capture
    skipped: tuple[str, ...]  # one sentence per view left out
    spread_deg: tuple[float, float]  # the board orientations' spread (strong, weak axis)
    board: BoardSpec


def detect_views(left: Sequence[NDArray[np.uint8]], right: Sequence[NDArray[np.uint8]],
                 board: BoardSpec) -> list[ViewCorners]:
    """Corners in every pair, the right image's in the order of the left's."""
    if len(left) != len(right):
        raise CalibrationError("mismatched_capture", f"{len(left)} left images but {len(right)} right ones: "
                                                     "capture the two cameras together, one pair per board pose")
    views = []
    for image_l, image_r in zip(left, right):
        cl, cr = find_corners(image_l, board), find_corners(image_r, board)
        if cl is not None:
            cl = canonical_order(cl)
            if cr is not None:
                cr = match_order(cl, cr)
        elif cr is not None:
            cr = canonical_order(cr)
        views.append(ViewCorners(cl, cr))
    return views


def _usable(views: Sequence[ViewCorners], min_views: int) -> tuple[list[int], list[str]]:
    """The views seen by both cameras; a clear error when there are too few of them."""
    used, skipped = [], []
    for i, view in enumerate(views):
        if view.both:
            used.append(i)
        elif view.left is None and view.right is None:
            skipped.append(f"view {i + 1}: the board was not found in either image")
        else:
            missing = "right" if view.right is None else "left"
            skipped.append(f"view {i + 1}: the board was found in the {'left' if missing == 'right' else 'right'} "
                           f"image only, not (wholly) in the {missing} one")
    if len(used) >= min_views:
        return used, skipped
    left_only = sum(v.left is not None and v.right is None for v in views)
    right_only = sum(v.right is not None and v.left is None for v in views)
    total = len(views)
    if total and (left_only + right_only) >= max(total // 2, 1) and len(used) < min_views:
        side = "right" if left_only >= right_only else "left"
        raise CalibrationError(
            "board_out_of_view",
            f"the board was out of the {side} camera's view in {max(left_only, right_only)} of {total} views "
            f"(found in both in {len(used)}; {min_views} are needed): hold it where both cameras see all of it "
            f"with its white border - nearer the middle of the image or farther away. "
            + "; ".join(skipped))
    raise CalibrationError(
        "too_few_views",
        f"the whole board was found in both images in only {len(used)} of {total} views; at least {min_views} are "
        f"needed: capture more board poses (earthcut's capture plan lists 15)"
        + (". " + "; ".join(skipped) if skipped else ""))


def calibrate_stereo(views: Sequence[ViewCorners], board: BoardSpec, image_size: tuple[int, int],
                     nominal: Lens, min_views: int = MIN_VIEWS,
                     min_spread_deg: float = MIN_SPREAD_DEG) -> StereoCalibration:
    """Intrinsics, distortion and right-from-left transform from the corners of a capture.

    ``image_size`` is (width, height); ``nominal`` (the data sheet's intrinsics) serves only
    the orientation check, never as the solution's start.
    """
    used, skipped = _usable(views, min_views)
    left = [np.asarray(views[i].left, np.float32).reshape(-1, 1, 2) for i in used]
    right = [np.asarray(views[i].right, np.float32).reshape(-1, 1, 2) for i in used]
    spread = orientation_spread(board_normals([c.reshape(-1, 2) for c in left], board, nominal))
    problem = conditioning_problem(spread, min_spread_deg)
    if problem is not None:
        raise CalibrationError("poor_conditioning", problem)
    size = (int(image_size[0]), int(image_size[1]))
    skipped = list(skipped)
    while True:  # each camera alone; a view with a falsely detected corner is left out and the cameras solved again
        objects = [board.object_points().astype(np.float32)] * len(used)
        rms_l, k_l, d_l, worst_l = _calibrate_one(objects, left, size)
        rms_r, k_r, d_r, worst_r = _calibrate_one(objects, right, size)
        worst = np.maximum(worst_l, worst_r)
        bad = int(np.argmax(worst))
        if worst[bad] <= OUTLIER_PX:
            break
        side = "left" if worst_l[bad] >= worst_r[bad] else "right"
        skipped.append(f"view {used[bad] + 1}: a corner in the {side} image is {worst[bad]:.1f} px from where the "
                       f"calibrated camera puts it (a false detection): left out")
        del used[bad], left[bad], right[bad]
        if len(used) < min_views:
            raise CalibrationError("too_few_views", f"only {len(used)} views are left once those with falsely "
                                                    f"detected corners are out; at least {min_views} are needed: "
                                                    f"capture more board poses. " + "; ".join(skipped))
    out = cv2.stereoCalibrateExtended(objects, left, right, k_l, d_l, k_r, d_r, size, None, None,
                                      flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=CRITERIA)
    rms, k_l, d_l, k_r, d_r, rotation, translation = out[:7]
    per_view = out[-1]
    rig = StereoRig(_lens(k_l, d_l, size), _lens(k_r, d_r, size),
                    Transform(np.asarray(rotation, float), np.asarray(translation, float).reshape(3)))
    return StereoCalibration(rig, float(rms), float(rms_l), float(rms_r),
                             tuple((float(a), float(b)) for a, b in np.asarray(per_view).reshape(-1, 2)),
                             tuple(used), tuple(skipped), (spread.strong_deg, spread.weak_deg), board)


def _calibrate_one(objects: list[NDArray[np.float32]], corners: list[NDArray[np.float32]],
                   size: tuple[int, int]) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """Zhang's method for one camera: RMS, camera matrix, distortion and each view's largest corner residual [px]."""
    rms, matrix, distortion, rvecs, tvecs = cv2.calibrateCamera(objects, corners, size, None, None,
                                                                criteria=CRITERIA)
    worst = np.array([np.linalg.norm(cv2.projectPoints(o, r, t, matrix, distortion)[0].reshape(-1, 2)
                                     - c.reshape(-1, 2), axis=1).max()
                      for o, c, r, t in zip(objects, corners, rvecs, tvecs)])
    return float(rms), matrix, distortion, worst


def _lens(matrix: FloatArray, distortion: FloatArray, size: tuple[int, int]) -> Lens:
    k, d = np.asarray(matrix, float), np.asarray(distortion, float).ravel()
    d = np.concatenate([d, np.zeros(max(5 - d.size, 0))])[:5]
    return Lens(size[0], size[1], float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]),
                tuple(float(x) for x in d))  # type: ignore[arg-type]


__all__ = ["MIN_VIEWS", "StereoCalibration", "ViewCorners", "calibrate_stereo", "detect_views"]
