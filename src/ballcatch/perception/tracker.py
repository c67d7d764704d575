"""The paper's colour tracker (III-A), one per camera.

Per frame: HSV threshold -> opening (1 erosion, 1 dilation) -> connected blobs -> the ball's blob
-> its first-order moments (centroid). After a detection in the full 1280x1024 frame the search
shrinks to a 180x180 window centred on the linear prediction from the last two centroids; when
the ball is lost in the window, the same frame is searched again in full. Beyond the paper, the
window grows to 1.5 times the ball's last image size when the ball is closer than about 1.1 m
(its image is then wider than 120 px; 215 px at 0.75 m in front of the cameras).

Beyond the paper, which took the moments of the whole thresholded image, the mask is split into
connected blobs and each is checked for plausibility (area, fill ratio between a disc's and a
box's, aspect ratio), so that a distractor of the ball's colour is rejected instead of dragging
the centroid; the plausible blobs are ranked, nearest the predicted position first. Alone, a
tracker takes the first; `StereoTracker` chooses the pair of both cameras' candidates that
matches in 3D (epipolar distance and the ball's expected image size). The blob nearest the
prediction cut by the window border triggers a full-frame search.

A blob cut by the image border is not measured by its centroid (half a ball cut off moves it by
0.42 radii) but by its visible rim (`ballcatch.perception.rim`): the contour points on the
border are dropped and a cone (with the camera known) or a circle is fitted to the rest. It is
kept when at least `MIN_RIM_FRACTION` of the outline is visible, the fit is tight (rms within
`MAX_RIM_RMS` px), the ball is of a plausible size and the blob fills the visible part of the
fitted outline; its quality is the visible fraction times exp(-rms / 1 px), below a full
view's.
No detection is a value, `NoDetection(reason)`, never an exception.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Protocol

import cv2
import numba
import numpy as np
from numpy.typing import NDArray

from ballcatch.config import PerceptionConfig
from ballcatch.perception.camera import PinholeCamera
from ballcatch.perception.rim import cone_inliers, fit_circle, fit_cone
from ballcatch.perception.sphere import sphere_ellipse

Array = NDArray[np.float64]

#: Fill ratio (area / bounding-box area) of an ideal disc.
DISC_FILL = np.pi / 4.0
_OPENING_KERNEL = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))
#: A ball cut by the image border is measured from its rim when at least this fraction of its
#: outline is visible (0.4: cut by up to 0.65 of its diameter; by half, 0.5 is left).
MIN_RIM_FRACTION = 0.4
#: Largest rms distance of the rim points from the fitted outline, px.
MAX_RIM_RMS = 1.0
#: Contour points within this distance of the image border are the cut, not the rim, px.
_RIM_MARGIN = 1.5
#: Fewest rim points for a fit.
_MIN_RIM_POINTS = 16
#: Range of the blob's area over the area of the fitted outline inside the image: for a ball
#: cut by the border, and for one partly hidden by an object in front of it.
_RIM_FILL = (0.8, 1.2)
_OCCLUDED_FILL = (0.3, 0.92)
#: A blob that fills its bounding box outside this range is not a whole disc (pi/4 = 0.785; a
#: sphere's ellipse at 45 degrees in the image corner: 0.74): an object in front of the ball
#: may have cut a chord off it (more: across its box's sides, less: across a corner).
_DISC_FILL_RANGE = (0.73, 0.81)


@numba.njit(cache=True, inline="always")
def _root(parent: NDArray[np.int32], a: int) -> int:
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@numba.njit(cache=True)
def _runs(mask: NDArray[np.uint8], box: tuple[int, int, int, int]):
    """The runs of non-zero pixels of ``mask`` inside ``box`` (x, y, w, h), row by row: their
    rows and [x0, x1) (n,) int32 each, and the union-find parents of their 8-connected sets."""
    bx, by, bw, bh = box
    x_end, y_end = bx + bw, by + bh
    n = 0  # the runs, counted first
    for y in range(by, y_end):
        row, x = mask[y], bx
        while x < x_end:
            if row[x] == 0:
                x += 1
                continue
            while x < x_end and row[x] != 0:
                x += 1
            n += 1
    rows, starts, ends = np.empty(n, np.int32), np.empty(n, np.int32), np.empty(n, np.int32)
    parent = np.empty(n, np.int32)
    k = 0
    previous, current = 0, 0  # the previous row's runs: [previous, current)
    for y in range(by, y_end):
        row, x = mask[y], bx
        first = k
        p = previous
        while x < x_end:
            if row[x] == 0:
                x += 1
                continue
            start = x
            while x < x_end and row[x] != 0:
                x += 1
            rows[k], starts[k], ends[k], parent[k] = y, start, x, k
            # join the previous row's runs that touch [start - 1, x] (8-connected)
            while p < current and ends[p] < start:
                p += 1
            q = p
            while q < current and starts[q] <= x:
                a, b = _root(parent, q), _root(parent, k)
                if a < b:
                    parent[b] = a
                elif b < a:
                    parent[a] = b
                q += 1
            if q > p:
                p = q - 1  # it may touch the next run of this row too
            k += 1
        previous, current = first, k
    return rows, starts, ends, parent


@numba.njit(cache=True)
def label_blobs(mask: NDArray[np.uint8], box: tuple[int, int, int, int]):
    """``cv2.connectedComponentsWithStats(mask, connectivity=8)`` of a mask whose non-zero
    pixels all lie in ``box`` (x, y, w, h; cv2.boundingRect): the label count, the labels
    (h, w) int32, the stats (count, 5) int32 (left, top, width, height, area) and the
    centroids (count, 2), the same numbers: components numbered in the order of their first
    2 x 2 block (rows 2i, 2i + 1), as OpenCV's block-based labelling numbers them; a centroid
    is the exact sum of the coordinates over the area. The background, label 0, is not
    measured (zeros, NaN centroid). From the runs of each row, so about the cost of the
    pixels of the ball: OpenCV's statistics cost ten times its labelling, and its labelling,
    split over threads, twice as much processor time as alone."""
    h, w = mask.shape
    rows, starts, ends, parent = _runs(mask, box)
    n = rows.size
    per_row = (w + 1) // 2
    never = np.iinfo(np.int64).max
    first = np.full(n, never, np.int64)  # of each set's root: its first block
    for k in range(n):
        r = _root(parent, k)
        first[r] = min(first[r], (rows[k] // 2) * per_row + starts[k] // 2)
    roots = np.nonzero(first < never)[0]
    order = roots[np.argsort(first[roots])]
    final = np.zeros(n, np.int32)
    for i in range(order.size):
        final[order[i]] = i + 1
    count = order.size + 1
    labels = np.zeros((h, w), np.int32)
    left, right = np.full(count, w, np.int32), np.full(count, -1, np.int32)
    top, bottom = np.full(count, h, np.int32), np.full(count, -1, np.int32)
    area = np.zeros(count, np.int32)
    sum_x, sum_y = np.zeros(count, np.uint64), np.zeros(count, np.uint64)
    for k in range(n):
        label, y, x0, x1 = final[_root(parent, k)], rows[k], starts[k], ends[k]
        labels[y, x0:x1] = label
        length = x1 - x0
        left[label], right[label] = min(left[label], x0), max(right[label], x1 - 1)
        top[label], bottom[label] = min(top[label], y), max(bottom[label], y)
        area[label] += length
        sum_x[label] += np.uint64(length * (x0 + x1 - 1) // 2)
        sum_y[label] += np.uint64(length * y)
    stats = np.zeros((count, 5), np.int32)
    centroids = np.full((count, 2), np.nan)
    for label in range(1, count):
        stats[label, 0], stats[label, 1] = left[label], top[label]
        stats[label, 2] = right[label] - left[label] + 1
        stats[label, 3] = bottom[label] - top[label] + 1
        stats[label, 4] = area[label]
        centroids[label, 0] = np.float64(sum_x[label]) / np.float64(area[label])
        centroids[label, 1] = np.float64(sum_y[label]) / np.float64(area[label])
    return count, labels, stats, centroids


class RegionImage(Protocol):
    """An image whose pixels are drawn when they are read (the ``synthetic`` source's,
    `ballcatch.sim.synthetic.SyntheticImage`): ``shape`` and ``dtype`` as an array's, `region`
    the pixels of a window at the cost of the window, ``np.asarray`` all of them."""

    shape: tuple[int, ...]
    dtype: np.dtype

    def region(self, x0: int, y0: int, x1: int, y1: int) -> NDArray[np.uint8]: ...


def window_pixels(
    image: NDArray[np.uint8] | RegionImage, window: tuple[int, int, int, int]
) -> NDArray[np.uint8]:
    """The pixels of ``window`` (x0, y0, x1, y1) of an image: a view of an array, or what a
    `RegionImage` draws of it (only these pixels)."""
    x0, y0, x1, y1 = window
    if isinstance(image, np.ndarray):
        return image[y0:y1, x0:x1]
    return image.region(x0, y0, x1, y1)


@dataclass(frozen=True)
class Detection:
    """The ball found in one image.

    Attributes:
        centroid: (2,) first-order moments of the blob, px (full-image coordinates).
        area: blob area, px.
        fill_ratio: area over bounding-box area (an ideal disc: pi/4).
        aspect_ratio: longer over shorter bounding-box side (>= 1).
        quality: in [0, 1]: fill ratio relative to a disc times 1 / aspect ratio.
        window: (x0, y0, x1, y1) of the searched region, px; the whole image for a full search.
        full_frame: whether this came from a full-frame search.
        extent: the larger side of the blob's bounding box, px (for a rim fit: the fitted
            outline's diameter).
        rim_fraction: the fraction of the ball's outline that is visible: 1 for a whole blob,
            less for a ball cut by the image border and measured from its rim.
        centre_ray: for a rim fit with the camera known, the unit ray (3,) to the ball centre
            in the camera frame (``centroid`` is then its projection, not a blob centroid);
            None otherwise.
        rim_rms: rms distance of the rim points from the fitted outline, px (0: no rim fit).
    """

    centroid: Array
    area: int
    fill_ratio: float
    aspect_ratio: float
    quality: float
    window: tuple[int, int, int, int]
    full_frame: bool
    extent: int = 0
    rim_fraction: float = 1.0
    centre_ray: Array | None = None
    rim_rms: float = 0.0


@dataclass(frozen=True)
class NoDetection:
    """No ball in this image, and why: ``no_pixels`` (nothing of the ball's colour),
    ``implausible`` (blobs of the ball's colour, none of a ball's size and shape),
    ``truncated`` (the ball's blob touches the image border and too little of its rim is
    visible to measure it),
    ``cut_by_window`` (internal: a blob crosses the search window's edge, so the frame is
    searched again in full),
    ``bad_image`` (wrong size or type)."""

    reason: str
    full_frame: bool


@dataclass(frozen=True)
class _Blob:
    centroid: Array
    area: int
    bbox: tuple[int, int, int, int]  # x, y, w, h in full-image coordinates
    fill_ratio: float
    aspect_ratio: float
    label: int = 0  # in the search's label image


class ColorTracker:
    """Colour tracker with window search for one camera.

    Args:
        cfg: thresholds, window size and plausibility limits.
        width, height: image size, px.
        camera: the calibrated camera, for the exact (cone) fit of a cut ball's rim; without
            it the rim is fitted with a circle in the image.
    """

    def __init__(
        self,
        cfg: PerceptionConfig,
        width: int,
        height: int,
        camera: PinholeCamera | None = None,
    ) -> None:
        self.cfg = cfg
        self.camera = camera
        self.width, self.height = width, height
        self._low = np.array(cfg.hsv_low, dtype=np.uint8)
        self._high = np.array(cfg.hsv_high, dtype=np.uint8)
        self._history: list[Array] = []  # last two centroids while tracking
        self._extent = 0  # the last blob's larger bounding-box side, px
        self.stats: Counter[str] = Counter()

    @property
    def tracking(self) -> bool:
        """Whether the next frame will be searched in a window."""
        return bool(self._history)

    def reset(self) -> None:
        """Forget the ball: the next frame is searched in full."""
        self._history.clear()
        self._extent = 0

    def predicted_window(self) -> tuple[int, int, int, int] | None:
        """(x0, y0, x1, y1) of the next search window, kept inside the image; None if lost."""
        if not self._history:
            return None
        predicted = self._predicted_centre()
        # the paper's 180 px, grown for a ball closer than about 1.1 m (wider than 120 px)
        size = max(self.cfg.window_size, math.ceil(1.5 * self._extent))
        x0 = min(max(round(predicted[0] - size / 2), 0), max(self.width - size, 0))
        y0 = min(max(round(predicted[1] - size / 2), 0), max(self.height - size, 0))
        return x0, y0, min(x0 + size, self.width), min(y0 + size, self.height)

    def process(self, image: NDArray[np.uint8] | RegionImage) -> Detection | NoDetection:
        """Find the ball in an RGB image (height, width, 3) uint8 (an array or a
        `RegionImage`: only the search window's pixels are read): the best candidate."""
        found = self.candidates(image)
        if isinstance(found, NoDetection):
            return found
        return self.commit(found[0])

    def candidates(self, image: NDArray[np.uint8] | RegionImage) -> list[Detection] | NoDetection:
        """All plausible ball blobs in the image, best first (nearest the predicted position
        while tracking, else the largest): the window first, the full frame if the window
        holds none. The tracking state is not changed: `commit` the one chosen (a stereo
        tracker chooses among both cameras' candidates), or `reset`."""
        self.stats["frames"] += 1
        if image.shape != (self.height, self.width, 3) or image.dtype != np.uint8:
            self.stats["bad_image"] += 1
            return NoDetection("bad_image", full_frame=False)
        window = self.predicted_window()
        if window is not None:
            self.stats["window_searches"] += 1
            found = self._search(image, window, full_frame=False)
            if not isinstance(found, NoDetection):
                return found
            self.stats["lost_in_window"] += 1
        self.stats["full_searches"] += 1
        found = self._search(image, (0, 0, self.width, self.height), full_frame=True)
        if isinstance(found, NoDetection):
            self.reset()
            self.stats[f"none_{found.reason}"] += 1
        return found

    def commit(self, detection: Detection) -> Detection:
        """Take ``detection`` as this frame's ball: it places the next window."""
        self.stats["detections"] += 1
        self._history = [*self._history[-1:], detection.centroid]
        self._extent = detection.extent
        return detection

    def _predicted_centre(self) -> Array | None:
        if not self._history:
            return None
        last = self._history[-1]
        return 2.0 * last - self._history[0] if len(self._history) == 2 else last

    def _search(
        self,
        image: NDArray[np.uint8] | RegionImage,
        window: tuple[int, int, int, int],
        full_frame: bool,
    ) -> list[Detection] | NoDetection:
        x0, y0 = window[:2]
        hsv = cv2.cvtColor(window_pixels(image, window), cv2.COLOR_RGB2HSV)
        mask = cv2.inRange(hsv, self._low, self._high)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _OPENING_KERNEL)  # 1 erosion, 1 dilation
        _, labels, stats, centroids = label_blobs(mask, cv2.boundingRect(mask))
        min_area = self.cfg.min_blob_area // 4  # smaller: speckle
        blobs = [
            _Blob(
                centroid=centroids[k] + (x0, y0),
                area=area,
                bbox=(left + x0, top + y0, width, height),
                fill_ratio=area / (width * height),
                aspect_ratio=max(width, height) / min(width, height),
                label=k,
            )
            for k, (left, top, width, height, area) in enumerate(stats.tolist())
            if k > 0 and area >= min_area
        ]
        if not blobs:
            return NoDetection("no_pixels", full_frame)
        blobs = self._rank(blobs)
        image_region = (0, 0, self.width, self.height)
        nearest = blobs[0]
        if (
            not full_frame
            and self._touches(nearest, window)
            and not self._touches(nearest, image_region)
        ):
            self.stats["cut_by_window"] += 1  # the window cut the ball's blob: look at all of it
            return NoDetection("cut_by_window", full_frame)
        found, truncated = [], False
        for blob in blobs:
            at_border = self._touches(blob, image_region)
            if at_border and blob.area >= self.cfg.min_blob_area:
                if not full_frame and self._crosses_inner_edge(blob, window):
                    truncated = True  # partly outside the window too: the full search sees it
                    continue
                detection = self._rim_detection(blob, labels, window, full_frame)
                if detection is None:
                    self.stats["rejected_truncated"] += 1
                    truncated = True
                else:
                    self.stats["rim_fits"] += 1
                    found.append(detection)
            elif not (
                self._plausible(blob)
                and _DISC_FILL_RANGE[0] <= blob.fill_ratio <= _DISC_FILL_RANGE[1]
            ):
                # a ball partly hidden in front of it is measured from its rim; else as before
                detection = None
                if blob.area >= self.cfg.min_blob_area and (
                    full_frame or not self._touches(blob, window)
                ):
                    detection = self._rim_detection(blob, labels, window, full_frame, occluded=True)
                if detection is not None:
                    self.stats["occluded_rim_fits"] += 1
                    found.append(detection)
                elif not self._plausible(blob):
                    self.stats["rejected_implausible"] += 1
                elif full_frame or not self._touches(blob, window):
                    found.append(self._detection(blob, window, full_frame))
            elif at_border:
                self.stats["rejected_truncated"] += 1
                truncated = True
            elif full_frame or not self._touches(blob, window):
                found.append(self._detection(blob, window, full_frame))
        if not found:
            return NoDetection("truncated" if truncated else "implausible", full_frame)
        return found

    def _detection(self, blob: _Blob, window, full_frame: bool) -> Detection:
        quality = min(blob.fill_ratio / DISC_FILL, 1.0) / blob.aspect_ratio
        return Detection(
            centroid=blob.centroid,
            area=blob.area,
            fill_ratio=float(blob.fill_ratio),
            aspect_ratio=float(blob.aspect_ratio),
            quality=float(quality),
            window=window,
            full_frame=full_frame,
            extent=max(blob.bbox[2], blob.bbox[3]),
        )

    def _rim_detection(
        self, blob: _Blob, labels: NDArray, window, full_frame: bool, occluded: bool = False
    ) -> Detection | None:
        """The ball measured from the visible rim of a blob cut by the image border (or, with
        ``occluded``, by an object in front of it: the rim is the contour's points on one
        outline that holds all the others), or None when too little of it is visible, the fit
        is loose, or the blob does not fill the visible part of the outline."""
        x, y, w, h = blob.bbox
        wx, wy = window[0], window[1]
        sub = (labels[y - wy : y - wy + h, x - wx : x - wx + w] == blob.label).astype(np.uint8)
        contours, _ = cv2.findContours(sub, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        points = np.vstack([c.reshape(-1, 2) for c in contours]).astype(float)
        points += np.array([x, y], dtype=float)
        m = _RIM_MARGIN
        keep = (
            (points[:, 0] > m)
            & (points[:, 1] > m)
            & (points[:, 0] < self.width - 1 - m)
            & (points[:, 1] < self.height - 1 - m)
        )
        rim = points[keep]
        if len(rim) < _MIN_RIM_POINTS:
            return None
        camera = self.camera
        if camera is not None:
            ideal = camera.undistort_pixels(rim)
            rays = np.column_stack([ideal, np.ones(len(ideal))]) @ np.linalg.inv(camera.K).T
            scale = camera.focal_length_px
        else:  # a circle in the image is a cone of nearly parallel rays
            scale = 1e4 * max(self.width, self.height)
            rays = np.column_stack(
                [rim - (self.width / 2, self.height / 2), np.full(len(rim), scale)]
            )
        if occluded:
            inliers = cone_inliers(rays, 1.0 / scale)
            if inliers is None or np.count_nonzero(inliers) < _MIN_RIM_POINTS:
                return None
            rim, rays = rim[inliers], rays[inliers]
        if camera is not None:
            fit = fit_cone(rays)
            f = camera.focal_length_px
            rms = fit.rms * f
            # contour points are the outermost blob pixels' centres: half a pixel inside
            sine = np.sin(fit.half_angle + 0.5 / f)
            if not (fit.axis[2] > 0.0 and 0.0 < sine < 0.5):
                return None
            ellipse = sphere_ellipse(camera.K, fit.axis, sine)
            centre, axes, angle = ellipse.centre, ellipse.semi_axes, ellipse.angle
            centroid = camera.project(camera.p_world_cam + camera.R_world_cam @ fit.axis)[0]
            centre_ray = fit.axis
        else:
            fit = fit_circle(rim)
            rms = fit.rms
            radius = fit.radius + 0.5
            centre, axes, angle = fit.centre, np.array([radius, radius]), 0.0
            centroid, centre_ray = fit.centre, None
        if fit.coverage < MIN_RIM_FRACTION or rms > MAX_RIM_RMS:
            return None
        full_area = np.pi * axes[0] * axes[1]
        if not self.cfg.min_blob_area <= full_area <= self.cfg.max_blob_area:
            return None
        visible = self._visible_area(centre, axes, angle)
        low, high = _OCCLUDED_FILL if occluded else _RIM_FILL
        if not (visible > 0 and low <= blob.area / visible <= high):
            return None
        return Detection(
            centroid=np.asarray(centroid, dtype=float),
            area=blob.area,
            fill_ratio=float(blob.fill_ratio),
            aspect_ratio=float(blob.aspect_ratio),
            quality=float(fit.coverage * np.exp(-rms)),
            window=window,
            full_frame=full_frame,
            extent=int(np.ceil(2.0 * axes[0])),
            rim_fraction=float(fit.coverage),
            centre_ray=centre_ray,
            rim_rms=float(rms),
        )

    def _visible_area(self, centre: Array, axes: Array, angle: float) -> int:
        """Pixels of the image inside an ellipse (centre, semi-axes, major-axis angle)."""
        a, b = axes
        x0, y0 = (max(int(np.floor(c - a)), 0) for c in centre)
        x1 = min(int(np.ceil(centre[0] + a)), self.width - 1)
        y1 = min(int(np.ceil(centre[1] + a)), self.height - 1)
        if x1 < x0 or y1 < y0:
            return 0
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1) - centre[0], np.arange(y0, y1 + 1) - centre[1])
        c, s = np.cos(angle), np.sin(angle)
        along, across = c * gx + s * gy, -s * gx + c * gy
        return int(np.count_nonzero((along / a) ** 2 + (across / b) ** 2 <= 1.0))

    def _crosses_inner_edge(self, blob: _Blob, window: tuple[int, int, int, int]) -> bool:
        """Whether the blob touches a side of the window that is not on the image border."""
        x, y, w, h = blob.bbox
        x0, y0, x1, y1 = window
        return (
            (x <= x0 and x0 > 0)
            or (y <= y0 and y0 > 0)
            or (x + w >= x1 and x1 < self.width)
            or (y + h >= y1 and y1 < self.height)
        )

    def _rank(self, blobs: list[_Blob]) -> list[_Blob]:
        """Nearest the predicted position first while tracking, else the largest first."""
        if len(blobs) < 2:
            return blobs
        target = self._predicted_centre()
        if target is not None:
            return sorted(blobs, key=lambda b: float(np.sum((b.centroid - target) ** 2)))
        return sorted(blobs, key=lambda b: -b.area)

    def _plausible(self, blob: _Blob) -> bool:
        cfg = self.cfg
        return (
            cfg.min_blob_area <= blob.area <= cfg.max_blob_area
            and cfg.min_fill_ratio <= blob.fill_ratio <= cfg.max_fill_ratio
            and blob.aspect_ratio <= cfg.max_aspect_ratio
        )

    @staticmethod
    def _touches(blob: _Blob, region: tuple[int, int, int, int]) -> bool:
        x, y, w, h = blob.bbox
        x0, y0, x1, y1 = region
        return x <= x0 or y <= y0 or x + w >= x1 or y + h >= y1
