"""The slaves' callbacks guarded: an exception or a wrong value reference is logged with status
error and refused, never raised into pythonfmu or pythonfmu3.

Runs inside the FMUs and imports nothing but the standard library.
"""
import functools

try:                                # inside an FMU, beside contract
    from contract import message
except ImportError:                 # the package, imported by the tools
    from fmu_src.contract import message

# pythonfmu and pythonfmu3 turn a Python exception in a slave callback into a fatal status,
# release the instance's Python objects and release them again when the instance is freed;
# a later garbage collection then crashes the host. A finite float can still overflow
# (x**2 of 1e200 raises OverflowError), so the slaves' callbacks are wrapped: whatever they
# raise is logged with status error and turned into the refusal the FMUs use anyway.
def failure(err):
    """The text of ``err`` for a log line: its type and its message."""
    return message("failure", kind=type(err).__name__, error=str(err))


def _variable_named(var, vr):
    """``phi (value reference 14), an Integer`` for the access messages."""
    if var is None:
        return message("no_variable", vr=str(vr))
    kind = type(var).__name__
    article = "an" if kind[:1] in "AEIOU" else "a"
    return message("variable", name=var.name, vr=str(vr), article=article, kind=kind)


def checked_get(function, kind, placeholder, get):
    """The package's getter ``get`` (e.g. pythonfmu's ``Fmi2Slave.get_integer``) for the FMI
    function ``function``, refusing a value reference that is not a variable of class
    ``kind``: pythonfmu and pythonfmu3 would raise TypeError (KeyError for an unknown one),
    which their C++ turns into status fatal. Instead one line with status error names the
    variable and the host gets ``placeholder`` for every value. (The C++ of both packages
    has no path from Python to status error for a get or set: a return is OK, an exception
    fatal.)"""
    def getter(self, vrs):
        variables = self.vars
        for vr in vrs:
            var = variables.get(vr)
            if not isinstance(var, kind):
                self.log_error(f"{self.modelName}: " + message(
                    "get_wrong_type", call=function, variable=_variable_named(var, vr),
                    placeholder=repr(placeholder)))
                return [placeholder] * len(vrs)
        return get(self, vrs)
    return getter


def checked_set(function, kind, set_):
    """The package's setter ``set_`` for the FMI function ``function``, refusing (as
    :func:`checked_get`) a value reference that is not a variable of class ``kind``: nothing
    is set, one line with status error names the variable, and the instance refuses every
    later step (discard), as a host that went on would run a configuration it did not
    ask for. A successful set drops the cached outputs."""
    def setter(self, vrs, values):
        variables = self.vars
        for vr in vrs:
            var = variables.get(vr)
            if not isinstance(var, kind):
                self.refuse(message("set_wrong_type", call=function,
                                    variable=_variable_named(var, vr)))
                return
        set_(self, vrs, values)
        self._out = None
    return setter


def guarded_step(step):
    """Wrap ``do_step``: an exception is logged and the step refused (discard)."""
    @functools.wraps(step)
    def do_step(self, current_time, step_size):
        try:
            return step(self, current_time, step_size)
        except Exception as err:
            self.log_error(f"{self.modelName}: " + message(
                "step_failed", t=f"{current_time:.6g}", error=failure(err)))
            return False
    return do_step


def guarded_initialization(initialize):
    """Wrap ``exit_initialization_mode``: an exception refuses the configuration."""
    @functools.wraps(initialize)
    def exit_initialization_mode(self):
        try:
            return initialize(self)
        except Exception as err:
            return self.refuse(f"initialization failed ({failure(err)})")
    return exit_initialization_mode


def guarded_outputs(outputs):
    """Wrap ``_outputs``: an exception gives fail-safe zeros (logged, not cached)."""
    @functools.wraps(outputs)
    def _outputs(self):
        try:
            return outputs(self)
        except Exception as err:
            self.log_error(f"{self.modelName}: outputs failed ({failure(err)}) for inputs "
                           f"{self.inputs}; fail-safe zeros until they can be computed")
            return (0.0,) * len(self._output_index)
    return _outputs
