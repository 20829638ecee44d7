"""The committed model files are exactly what the derivation script makes (slow: `make eval`)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fiton_usd.models._io import model_file

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_derivation_reproduces_the_committed_model_files_bit_for_bit(tmp_path):
    # Fetches anny==0.6.2 from PyPI into the user cache on first run (48 MB).
    subprocess.run([sys.executable, str(ROOT / "tools" / "derive_open_models.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True)
    committed = {p.name for p in model_file("").iterdir() if p.is_file()}
    made = sorted(p.name for p in tmp_path.iterdir())
    assert set(made) <= committed  # (open-head-landmarks.npz comes from tools/derive_face_landmarks.py)
    for name in made:
        assert (tmp_path / name).read_bytes() == model_file(name).read_bytes(), f"{name} differs"


@pytest.mark.slow
def test_face_landmark_correspondence_is_reproduced_bit_for_bit(tmp_path):
    out = tmp_path / "open-head-landmarks.npz"
    subprocess.run([sys.executable, str(ROOT / "tools" / "derive_face_landmarks.py"), "--out", str(out)],
                   check=True, capture_output=True)
    assert out.read_bytes() == model_file("open-head-landmarks.npz").read_bytes()
