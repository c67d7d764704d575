"""Stereo calibration files in OpenCV's own format (``cv2.FileStorage`` YAML).

The key names are those of OpenCV's stereo calibration sample (``stereo_calib.cpp``), so that a
user with real cameras drops in the files it writes:

========================  =====================================================================
``M1``, ``M2``            3x3 camera matrices, px
``D1``, ``D2``            distortion coefficients (1xN, N in 4, 5, 8, 12, 14)
``R``, ``T``              camera 2 relative to camera 1: ``p_cam2 = R p_cam1 + T`` (T in m)
``image_width``,          image size, px
``image_height``
``R_world_cam1``,         optional: camera 1 in the world, ``p_world = R_world_cam1 p_cam1 +
``t_world_cam1``          t_world_cam1``. Without them positions are reported in camera 1's frame.
========================  =====================================================================
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ballcatch.atomic import atomic_path
from ballcatch.config import InputError
from ballcatch.perception.camera import PinholeCamera, StereoRig

REQUIRED_KEYS = ("M1", "D1", "M2", "D2", "R", "T", "image_width", "image_height")
#: The largest image side a calibration may give, px (the scenario's ``cameras.width`` cap).
MAX_IMAGE_SIDE = 16384


class CalibrationError(InputError):
    """A calibration file is missing, unreadable, or holds an invalid value (named in the text)."""


def save_stereo_calibration(rig: StereoRig, path: str | os.PathLike) -> None:
    """Write ``rig`` as an OpenCV stereo calibration YAML file (with the world registration
    when the rig is registered); atomically: a temporary name, renamed when complete."""

    with atomic_path(path) as temporary:
        _write_stereo_calibration(rig, temporary)


def _write_stereo_calibration(rig: StereoRig, path: Path) -> None:
    c1, c2 = rig.camera1, rig.camera2
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        storage.write("image_width", int(c1.width))
        storage.write("image_height", int(c1.height))
        storage.write("M1", c1.K)
        storage.write("D1", c1.dist.reshape(1, -1))
        storage.write("M2", c2.K)
        storage.write("D2", c2.dist.reshape(1, -1))
        storage.write("R", rig.R)
        storage.write("T", rig.T.reshape(3, 1))
        if rig.registered:
            storage.write("R_world_cam1", c1.R_world_cam)
            storage.write("t_world_cam1", c1.p_world_cam.reshape(3, 1))
    finally:
        storage.release()


def load_stereo_calibration(path: str | os.PathLike) -> StereoRig:
    """Read a stereo calibration YAML file; raise `CalibrationError` naming the bad key."""
    path = Path(path)
    if path.is_dir():
        raise CalibrationError(f"{path}: a directory, not a calibration file")
    if not path.is_file():
        raise FileNotFoundError(f"calibration file not found: {path}")
    try:
        return _load_stereo_calibration(path)
    except cv2.error as error:  # a node of the wrong kind (a number where a matrix belongs)
        text = str(error).strip().splitlines()[-1] if str(error).strip() else "OpenCV error"
        raise CalibrationError(f"{path}: not a stereo calibration ({text})") from None


def _load_stereo_calibration(path: Path) -> StereoRig:
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as error:  # OpenCV's parser errors surface as either
        raise CalibrationError(f"{path}: not a readable OpenCV YAML/XML file ({error})") from None
    if not storage.isOpened():
        raise CalibrationError(f"{path}: not a readable OpenCV YAML/XML file")
    try:
        missing = [key for key in REQUIRED_KEYS if storage.getNode(key).empty()]
        if missing:
            raise CalibrationError(f"{path}: missing key(s) {', '.join(missing)}")
        width = _read_int(storage, "image_width", path)
        height = _read_int(storage, "image_height", path)
        M1, M2 = (_read_matrix(storage, key, (3, 3), path) for key in ("M1", "M2"))
        D1, D2 = (_read_distortion(storage, key, path) for key in ("D1", "D2"))
        R = _read_rotation(storage, "R", path)
        T = _read_translation(storage, "T", path)
        registered = not storage.getNode("R_world_cam1").empty()
        if registered != (not storage.getNode("t_world_cam1").empty()):
            raise CalibrationError(f"{path}: R_world_cam1 and t_world_cam1 go together")
        if registered:
            R_world_cam1 = _read_rotation(storage, "R_world_cam1", path)
            t_world_cam1 = _read_translation(storage, "t_world_cam1", path)
        else:
            R_world_cam1, t_world_cam1 = np.eye(3), np.zeros(3)
    finally:
        storage.release()
    try:
        camera1 = PinholeCamera("stereo1", M1, D1, width, height, R_world_cam1, t_world_cam1)
        return StereoRig.from_relative(camera1, M2, D2, R, T, registered=registered)
    except ValueError as error:
        raise CalibrationError(f"{path}: {error}") from None


def _read_int(storage: cv2.FileStorage, key: str, path: Path) -> int:
    node = storage.getNode(key)
    if not (node.isInt() or node.isReal()):
        raise CalibrationError(f"{path}: {key} must be a positive integer, got a{_kind(node)}")
    value = node.real()
    if not (np.isfinite(value) and value > 0 and float(value).is_integer()):
        raise CalibrationError(f"{path}: {key} must be a positive integer, got {value}")
    if value > MAX_IMAGE_SIDE:
        raise CalibrationError(f"{path}: {key} must be <= {MAX_IMAGE_SIDE}, got {value:.0f}")
    return int(value)


def _kind(node: cv2.FileNode) -> str:
    kinds = (
        (node.isString, " string"),
        (node.isSeq, " sequence"),
        (node.isMap, " map"),
        (node.isInt, "n integer"),
        (node.isReal, " number"),
    )
    for test, name in kinds:
        if test():
            return name
    return " value of another kind"


def _matrix_node(storage: cv2.FileStorage, key: str, path: Path):
    node = storage.getNode(key)
    matrix = node.mat() if node.isMap() else None
    if matrix is None:
        raise CalibrationError(
            f"{path}: {key} must be an OpenCV matrix (!!opencv-matrix), got a{_kind(node)}"
        )
    return matrix


def _read_matrix(storage: cv2.FileStorage, key: str, shape: tuple[int, ...], path: Path):
    matrix = _matrix_node(storage, key, path)
    matrix = np.asarray(matrix, dtype=float)
    if matrix.size != int(np.prod(shape)):
        raise CalibrationError(
            f"{path}: {key} must be {'x'.join(map(str, shape))}, got {matrix.shape}"
        )
    if not np.all(np.isfinite(matrix)):
        raise CalibrationError(f"{path}: {key} holds non-finite values")
    return matrix.reshape(shape)


def _read_distortion(storage: cv2.FileStorage, key: str, path: Path):
    matrix = _matrix_node(storage, key, path)
    values = np.asarray(matrix, dtype=float).ravel()
    if values.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(values)):
        raise CalibrationError(f"{path}: {key} must hold 4, 5, 8, 12 or 14 finite coefficients")
    return values


def _read_rotation(storage: cv2.FileStorage, key: str, path: Path):
    R = _read_matrix(storage, key, (3, 3), path)
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0:
        raise CalibrationError(f"{path}: {key} is not a rotation matrix")
    return R


def _read_translation(storage: cv2.FileStorage, key: str, path: Path):
    T = _read_matrix(storage, key, (3,), path)
    if np.linalg.norm(T) > 100.0:
        raise CalibrationError(f"{path}: {key} must be within 100 m, got {np.linalg.norm(T):.4g} m")
    return T
