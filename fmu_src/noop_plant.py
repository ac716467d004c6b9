"""NoopPlant: the IWIPPlant interface with no model, a benchmark floor for the FMI calls.

Built on the same FMI 2.0 slave base as IWIPPlant (fmu_fmi2.Fmi2Slave), so the floor
carries the same variable plumbing and only the model work is missing.
"""
from fmu_fmi2 import Fmi2Slave

OUTPUTS = tuple((n, "1", f"no-op output {n}") for n in
                ("q1", "q2", "p1", "p2", "theta1", "theta2", "dq1", "dq2", "H",
                  "dtheta1", "dtheta2"))
_ZEROS = (0.0,) * len(OUTPUTS)


class NoopPlant(Fmi2Slave):
    """Input u, the plant's eleven outputs, a do_step that does nothing."""

    description = "benchmark floor: IWIPPlant's variables, no computation"
    outputs_follow_inputs = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.real_inputs((("u", "N.m", "no-op input u"),))
        self.real_outputs(OUTPUTS)

    def _outputs(self):
        return _ZEROS

    def do_step(self, current_time, step_size):
        return True
