"""What the studies read of a closed loop: its part ``"studies"``.

:func:`analysis` reads ``loop.parts["studies"]`` (filled where the loops are made,
:mod:`cosim.systems.iwip`) into a :class:`Analysis`.
"""
from dataclasses import dataclass

#: The key of this layer's part in ``ClosedLoop.parts``.
KEY = "studies"


@dataclass(frozen=True)
class Analysis:
    """What the energy budget needs beyond the loop.

    Parameters
    ----------
    rim : callable or None
        ``rim(values)``: the plant state at the rim of the closed-loop energy's well (the
        lowest saddle of Hd the trajectory must not pass).
    """

    rim: object = None


def analysis(loop):
    """The :class:`Analysis` of ``loop``."""
    return Analysis(**loop.parts.get(KEY, {}))
