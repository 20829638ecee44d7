"""2-D body keypoints in one named layout, and readers for OpenPose and COCO JSON.

Every source is converted to :data:`BODY_25` (OpenPose's layout, a superset of
COCO-17): ``(25, 3)`` arrays of ``x, y`` in pixels of the upright photo and a
confidence in [0, 1] (0: not seen). MediaPipe's 33 pose landmarks map onto it
(neck and mid-hip are the midpoints of the shoulders and hips).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["BODY_25", "COCO_17", "from_coco", "from_mediapipe", "read_keypoints", "person_height_px",
           "choose_person", "missing_keypoints"]

BODY_25 = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder", "left_elbow",
    "left_wrist", "mid_hip", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
    "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear", "left_big_toe", "left_small_toe",
    "left_heel", "right_big_toe", "right_small_toe", "right_heel",
)
COCO_17 = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
    "right_knee", "left_ankle", "right_ankle",
)
#: BODY_25 name → MediaPipe pose landmark index (None: a midpoint, filled after).
_MEDIAPIPE = {
    "nose": 0, "right_shoulder": 12, "right_elbow": 14, "right_wrist": 16, "left_shoulder": 11,
    "left_elbow": 13, "left_wrist": 15, "right_hip": 24, "right_knee": 26, "right_ankle": 28,
    "left_hip": 23, "left_knee": 25, "left_ankle": 27, "right_eye": 5, "left_eye": 2, "right_ear": 8,
    "left_ear": 7, "left_big_toe": 31, "left_heel": 29, "right_big_toe": 32, "right_heel": 30,
}


def _midpoints(kp: np.ndarray) -> np.ndarray:
    index = BODY_25.index
    for mid, (a, b) in (("neck", ("left_shoulder", "right_shoulder")), ("mid_hip", ("left_hip", "right_hip"))):
        pa, pb = kp[index(a)], kp[index(b)]
        if pa[2] > 0 and pb[2] > 0:
            # halves first: the sum of two huge coordinates would overflow to inf
            kp[index(mid)] = [pa[0] / 2 + pb[0] / 2, pa[1] / 2 + pb[1] / 2, min(pa[2], pb[2])]
    return kp


def from_coco(points: np.ndarray) -> np.ndarray:
    """COCO-17 ``(17, 3)`` → BODY_25 ``(25, 3)`` (neck and mid-hip from midpoints; no feet)."""
    points = np.asarray(points, dtype=np.float64).reshape(17, 3)
    kp = np.zeros((25, 3))
    for i, name in enumerate(COCO_17):
        kp[BODY_25.index(name)] = points[i]
    return _midpoints(kp)


def from_mediapipe(landmarks: np.ndarray, width: int, height: int) -> np.ndarray:
    """MediaPipe's ``(33, 3)`` normalised ``x, y, visibility`` → BODY_25 in pixels."""
    landmarks = np.asarray(landmarks, dtype=np.float64)
    kp = np.zeros((25, 3))
    for name, i in _MEDIAPIPE.items():
        x, y, vis = landmarks[i]
        inside = 0.0 <= x <= 1.0 and 0.0 <= y <= 1.0
        kp[BODY_25.index(name)] = [x * width, y * height, float(vis) if inside else 0.0]
    return _midpoints(kp)


def _flat_numbers(value, path: Path, where: str, sizes: tuple[int, ...]) -> np.ndarray:
    """``value`` as a flat float64 array of one of ``sizes`` (0 allowed: nobody seen), finite."""
    try:
        flat = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{path}: {where} is not a list of numbers ({str(value)[:60]!r}); "
                         f"expected {' or '.join(map(str, sizes))} numbers x, y, confidence") from exc
    if flat.size and flat.size not in sizes:
        return flat
    if not np.isfinite(flat).all():
        raise InputError(f"{path}: {where} holds NaN or infinite values; give pixel coordinates and "
                         "confidences (0 for an unseen keypoint)")
    return flat


def _people_from_json(data, path: Path) -> list[np.ndarray]:
    if isinstance(data, dict) and "people" in data:  # OpenPose
        if not isinstance(data["people"], list):
            raise InputError(f"{path}: 'people' is a {type(data['people']).__name__}, not a list of people "
                             "(OpenPose writes {\"people\": [{\"pose_keypoints_2d\": [...]}, ...]})")
        people = []
        for k, person in enumerate(data["people"]):
            if not isinstance(person, dict):
                raise InputError(f"{path}: people[{k}] is a {type(person).__name__}, not an object with "
                                 "pose_keypoints_2d")
            flat = _flat_numbers(person.get("pose_keypoints_2d", []), path, f"people[{k}].pose_keypoints_2d",
                                 (75, 54))
            if flat.size == 75:
                people.append(flat.reshape(25, 3))
            elif flat.size == 54:  # OpenPose COCO-18
                coco18 = flat.reshape(18, 3)
                order = [0, 15, 14, 17, 16, 5, 2, 6, 3, 7, 4, 11, 8, 12, 9, 13, 10]
                people.append(from_coco(coco18[order]))
            elif flat.size:
                raise InputError(f"{path}: pose_keypoints_2d has {flat.size} values; expected 75 (BODY_25) "
                                 "or 54 (COCO-18)")
        return people
    annotations = data.get("annotations") if isinstance(data, dict) else data
    if isinstance(annotations, list) and annotations and isinstance(annotations[0], dict) \
            and "keypoints" in annotations[0]:  # COCO
        people = []
        for k, ann in enumerate(annotations):
            if not isinstance(ann, dict) or "keypoints" not in ann:
                raise InputError(f"{path}: annotations[{k}] is not an object with keypoints (COCO writes "
                                 "{\"annotations\": [{\"keypoints\": [x, y, v, ...]}, ...]})")
            flat = _flat_numbers(ann["keypoints"], path, f"annotations[{k}].keypoints", (51,))
            if flat.size != 51:
                raise InputError(f"{path}: a COCO annotation has {flat.size} keypoint values; expected 51")
            pts = flat.reshape(17, 3)
            pts[:, 2] = np.where(pts[:, 2] > 0, 1.0, 0.0)  # COCO visibility flags 0/1/2
            people.append(from_coco(pts))
        return people
    raise InputError(f"{path}: neither OpenPose ('people' with pose_keypoints_2d) nor COCO "
                     "('annotations' with keypoints) JSON")


def read_keypoints(path: str | Path) -> list[np.ndarray]:
    """Every person in an OpenPose (BODY_25 / COCO-18) or COCO-17 keypoint JSON, as BODY_25.

    Raises:
        InputError: the file is missing, not JSON, or of neither layout, or its keypoints are
            not finite numbers.
    """
    from ..jsonfile import read_json

    path = Path(path)
    if not path.is_file():
        raise InputError(f"keypoint file {str(path)!r} does not exist")
    data = read_json(path, "keypoint file", "give an OpenPose (BODY_25 / COCO-18) or COCO keypoint JSON file")
    return _people_from_json(data, path)


def person_height_px(kp: np.ndarray) -> float:
    """Vertical extent of the seen keypoints, pixels (a person's size in the photo)."""
    seen = kp[kp[:, 2] > 0]
    return float(np.ptp(seen[:, 1])) if len(seen) >= 2 else 0.0


def choose_person(people: list[np.ndarray], person: int | None) -> tuple[int, np.ndarray]:
    """The requested person, or the largest (by keypoint extent) when ``person`` is None.

    Raises:
        InputError: ``person`` is out of range (the message says how many there are).
    """
    if person is not None:
        if not 0 <= person < len(people):
            raise InputError(f"--person {person}: the photo has {len(people)} person(s); give 0..{len(people) - 1}")
        return person, people[person]
    sizes = [person_height_px(p) for p in people]
    best = int(np.argmax(sizes))
    return best, people[best]


def missing_keypoints(kp: np.ndarray, width: int, height: int, threshold: float = 0.3) -> list[str]:
    """Names of BODY_25 keypoints that are unseen or outside the frame."""
    out = []
    for i, name in enumerate(BODY_25):
        x, y, c = kp[i]
        if c < threshold or not (0 <= x < width and 0 <= y < height):
            out.append(name)
    return out
