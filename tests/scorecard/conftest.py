import textwrap

import pytest


@pytest.fixture
def userlaws(tmp_path, monkeypatch):
    """A module of the user's, outside the package and registered nowhere, on sys.path (and PYTHONPATH, for the
    worker processes): a controller that raises on its 10th call (its count survives reset), one that returns
    NaN at its 5th, and a working one (the robust LQR, wrapped)."""
    folder = tmp_path / "plugins"
    folder.mkdir()
    (folder / "userlaws.py").write_text(textwrap.dedent("""
        import numpy as np

        from pdip_mj import controllers


        class RaisesAtTen:
            name, label = "raises-at-ten", "Raises at its 10th call"

            def __init__(self):
                self.calls = 0
                self.inner = controllers.make("lqr", preset="robust")

            def reset(self):
                self.inner.reset()

            def __call__(self, time_step):
                self.calls += 1
                if self.calls == 10:
                    raise RuntimeError("the 10th call")
                return self.inner(time_step)


        class NaNAtFive:
            name, label = "nan-at-five", "NaN at its 5th call"

            def __init__(self):
                self.calls = 0

            def reset(self):
                self.calls = 0

            def __call__(self, time_step):
                self.calls += 1
                return np.array([np.nan, 0.0]) if self.calls == 5 else np.zeros(2)


        class MyController:
            name, label = "mine", "My controller"

            def __init__(self):
                self.inner = controllers.make("lqr", preset="robust")

            def reset(self):
                self.inner.reset()

            def __call__(self, time_step):
                return np.asarray(self.inner(time_step), dtype=float)
    """))
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", str(folder))
    return folder
