"""A pickle that tries to run code is refused with nothing executed."""

from __future__ import annotations

import os
import pickle

import pytest

from fiton_usd import models
from fiton_usd.errors import UnsafePickleError
from fiton_usd.models._pickle import safe_loads_pickle


class _RunsShell:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _Evaluates:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (eval, (f"open({str(self.marker)!r}, 'w').write('pwned')",))


@pytest.mark.parametrize("payload", [_RunsShell, _Evaluates])
def test_malicious_pickle_is_refused_without_side_effects(tmp_path, payload):
    marker = tmp_path / "marker"
    path = tmp_path / "SMPL_NEUTRAL.pkl"
    path.write_bytes(pickle.dumps({"v_template": payload(marker)}, protocol=2))
    refused = r"refused to load global (posix|os|builtins|__builtin__)\.(system|eval)"
    with pytest.raises(UnsafePickleError, match=refused):
        models.load(path)
    assert not marker.exists()


def test_reconstructor_cannot_build_arbitrary_classes(tmp_path):
    import copyreg

    class Evil:
        def __reduce__(self):
            return (copyreg._reconstructor, (dict, object, None))

    with pytest.raises(UnsafePickleError):
        safe_loads_pickle(pickle.dumps(Evil(), protocol=2))


def test_numpy_arrays_and_sparse_matrices_survive(smpl_file):
    path, payload = smpl_file
    import scipy.sparse as sp

    from fiton_usd.models._pickle import safe_load_pickle

    d = safe_load_pickle(path)
    assert sp.issparse(d["J_regressor"]) and d["J_regressor"].shape == (24, 60)
    assert d["shapedirs"].shape == (60, 3, 10)  # the chumpy Ch became an array
