"""Reading JSON files given by users (keypoints, patterns): size-capped, every failure an InputError."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from .errors import InputError

log = logging.getLogger(__name__)

__all__ = ["MAX_JSON_BYTES", "read_json"]

#: Largest JSON file read, bytes. An OpenPose file is a few kB per person, a COCO
#: keypoint file for a whole dataset split about 250 MB (person_keypoints_train2017.json);
#: a pattern a few kB. Larger files are refused before they are parsed.
MAX_JSON_BYTES = 512 * 2**20


def read_json(path: str | Path, what: str, fix: str):
    """Parse the JSON file at ``path``.

    Args:
        path: the file.
        what: what the file is, for messages (``"keypoint file"``).
        fix: what to do when it is not usable JSON (``"give an OpenPose or COCO file"``).

    Raises:
        InputError: the file is missing or unreadable, too large, not UTF-8, not JSON, or
            nested too deeply to parse; the message names the file and says what to do.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_JSON_BYTES:
            raise InputError(f"{what} {str(path)!r} is {size / 2**20:.0f} MB, more than the "
                             f"{MAX_JSON_BYTES // 2**20} MB a {what} can be; {fix}")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise InputError(f"cannot read {what} {str(path)!r}: it does not exist") from exc
    except OSError as exc:
        raise InputError(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} {str(path)!r} is not UTF-8 text (byte {exc.start}: {exc.reason}); {fix}") from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{str(path)!r}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg}); "
                         f"{fix}") from exc
    except RecursionError as exc:
        raise InputError(f"{str(path)!r}: JSON nested too deeply to read; {fix}") from exc
