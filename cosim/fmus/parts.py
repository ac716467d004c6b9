"""What the FMU writers read of a closed loop: its part ``"fmus"``.

:func:`sources` reads ``loop.parts["fmus"]`` (filled where the loops are made,
:mod:`cosim.systems.generated`) into a :class:`Sources`.
"""
from dataclasses import dataclass, field

#: The key of this layer's part in ``ClosedLoop.parts``.
KEY = "fmus"


@dataclass(frozen=True)
class Sources:
    """The build inputs of a loop's FMUs.

    Parameters
    ----------
    scripts : dict
        ``{fmi_version: {model: script path}}``: the pythonfmu/pythonfmu3 FMU scripts.
    slave_files : dict
        ``{model: [paths]}``: files and packages each FMU carries besides its FMI binding.
    native_models : dict
        ``{model: {"c": path, "module": path}}``: the generated C model of each FMU and its
        generated Python module (whose tables name the variables' roles), for the native
        build (:mod:`cosim.fmus.native`); empty when the loop has none.
    floor : dict
        ``{component: (model, script)}``: no-op FMUs with the same interfaces (bench floor).
    """

    scripts: dict
    slave_files: dict
    native_models: dict = field(default_factory=dict)
    floor: dict = field(default_factory=dict)


def sources(loop):
    """The :class:`Sources` of ``loop``."""
    return Sources(**loop.parts[KEY])
