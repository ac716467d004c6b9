"""The figures :mod:`cosim.running.plots` draws, kept for the tests to read."""
from cosim.running import plots


def drawn_figures(monkeypatch):
    """A list to which every figure ``plots`` makes from now on is appended (``plots.Figure``
    replaced, for this test, by a subclass that records its instances)."""
    drawn = []

    class Recorded(plots.Figure):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            drawn.append(self)

    monkeypatch.setattr(plots, "Figure", Recorded)
    return drawn
