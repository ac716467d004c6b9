"""Native FMUs: the generated C model of each FMU, the shared C wrapper, compiled.

A native FMU has the pythonfmu FMU's interface exactly: its ``modelDescription.xml`` is the
pythonfmu FMU's (same names, value references, units, descriptions, start values, output
dependencies, default experiment), with the C sources listed and a new GUID. The sources
under ``sources/`` are the hand-written wrapper (``fmu_src/native/``: the FMI 2.0 or 3.0
functions, statuses, logging, FMU state, the plant's and the controller's behaviour), the generated
model (``<Model>_model.c``, from the same symbolic design as the Python runtime: see
:mod:`controller.codegen.c`), ``variables.c`` (written here from the model description:
each value reference's type, causality, start value and role), ``contract.h`` (written here
from the limits and refusal messages of :mod:`fmu_src.contract`) and the FMI headers.
``sources/buildDescription.xml`` lists them for tools that compile source FMUs. The binary
for this platform is compiled with fmpy's CMake project (the one
:func:`fmpy.build.build_platform_binary` uses; CMake and a C compiler), and elsewhere than on
Windows the Windows x64 binary too, with the same project, sources and build type and the
mingw-w64 cross compiler, when it is installed. The binaries need only the C library and libm (on
Linux glibc 2.17 or later, ``fmu_src/native/portable.h``): no Python.
"""
import math
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
from fmpy import read_model_description
from fmpy.build import create_cmake_settings

import fmu_src
from cosim.core import fmi
from cosim.fmus import parts as fmu_parts
from cosim.systems.generated import _module
from fmu_src.adaptive_law import controller_outputs
from fmu_src.contract import (CONTROLLER, CONTROLLER_OUTPUTS, CONTROLLER_PARAMETERS,
                              INERTIA_ENTRIES, INPUT_COORDINATES, LIMITS, MAX_STATE, MESSAGES,
                              input_choices)

NATIVE_SRC = Path(fmu_src.__file__).resolve().parent / "native"
#: The Python the generated ``contract.h`` is written from.
CONTRACT = Path(fmu_src.__file__).resolve().parent / "contract.py"
#: The hand-written C every native FMU carries.
WRAPPER = ("portable.h", "slave_common.h", "plant_logic.h", "controller_logic.h",
           "noop_logic.h")
#: The FMI binding (the one file to compile) and the standard's headers, per FMI version.
BINDING = {2: "fmi2_slave.c", 3: "fmi3_slave.c"}
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
#: The folder of each platform's binary, per FMI version.
BINARY_DIRS = {"linux": {2: "linux64", 3: "x86_64-linux"},
               "windows": {2: "win64", 3: "x86_64-windows"}}
#: Debian's cross compiler for Windows x64 (package gcc-mingw-w64-x86-64).
MINGW = "x86_64-w64-mingw32-gcc"
TOOL = "adaptive-idapbc native (C generated from the system description)"


class NativeBuildError(RuntimeError):
    """A native FMU cannot be built here; the message says what is missing."""


def sources(loop, model, fmi=2):
    """The files a native FMU of ``model`` is compiled from (for staleness checks)."""
    native_models = fmu_parts.sources(loop).native_models
    if model not in native_models:
        raise NativeBuildError(f"closed loop {loop.name!r} has no generated C model of "
                               f"{model} (regenerate it: idapbc generate SYSTEM)")
    files = native_models[model]
    return [files["c"], files["module"], NATIVE_SRC / BINDING[fmi],
            *(NATIVE_SRC / f for f in WRAPPER), CONTRACT]


def _c_string(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_format(template):
    """A :data:`MESSAGES` template as a C format string: the limits written in, every other
    field ``%s``."""
    parts = re.split(r"\{(\w+)\}", template)
    return "".join(part.replace("%", "%%") if i % 2 == 0
                   else LIMITS[part].replace("%", "%%") if part in LIMITS else "%s"
                   for i, part in enumerate(parts))


def contract_h():
    """``contract.h``, from :mod:`fmu_src.contract`: ``MAX_STATE``; each refusal message of
    ``MESSAGES`` as a C format string (``MSG_<KEY>``, the limits written in and every other
    field ``%s``, in the order the template names them); the position of each of the
    controller's outputs (``OUT_<NAME>``, then ``OUT_ESTIMATE`` of the first estimated
    entry of M); the name of each of its fixed variables (``NAME_<NAME>``); the estimated
    entries (``EST_ENTRY_NAMES``) and the name formats of their parameters
    (``EST_NAME_<SUFFIX>``, ``%s`` the entry)."""
    fixed = [v for v in CONTROLLER if "{" not in v.name]
    estimator = [v for v in CONTROLLER if v.when == "estimator" and v.name.startswith("{e}")
                 and v.causality == "parameter"]
    lines = ["/* generated by cosim.fmus.native from fmu_src/contract.py (MAX_STATE, "
             "MESSAGES, CONTROLLER); do not edit */",
             f"#define MAX_STATE {MAX_STATE!r}",
             *(f"#define MSG_{key.upper()} {_c_string(_c_format(template))}"
               for key, template in MESSAGES.items()),
             *(f"#define OUT_{name.upper()} {i}" for i, name in enumerate(CONTROLLER_OUTPUTS)),
             f"#define OUT_ESTIMATE {len(CONTROLLER_OUTPUTS)}",
             *(f"#define NAME_{v.name.upper()} {_c_string(v.name)}" for v in fixed),
             "#define EST_ENTRY_NAMES {" + ", ".join(map(_c_string, INERTIA_ENTRIES)) + "}",
             *(f"#define EST_NAME{v.name[3:].upper()} {_c_string(v.name.replace('{e}', '%s'))}"
               for v in estimator)]
    return "\n".join(lines) + "\n"


def _roles(md, module):
    """``{vr: (role, index)}`` of every variable of the pythonfmu FMU's model description,
    from the generated module's tables (the roles the C logic reads)."""
    params = [row[0] for row in module.PARAMETERS]
    inputs = [row[0] for row in module.INPUTS]
    plant = hasattr(module, "STATE") and hasattr(module, "OUTPUTS")
    outputs = [row[0] for row in (module.OUTPUTS if plant else controller_outputs(module))]
    state = [row[0] + "_0" for row in module.STATE] if plant else []
    special = set(CONTROLLER_PARAMETERS) | {INPUT_COORDINATES}
    estimator = [row[0] for row in getattr(module, "ESTIMATOR", ())]
    roles = {}
    for v in md.modelVariables:
        n = v.name
        if v.causality == "independent":
            roles[n] = ("time", 0)
        elif v.causality == "output":
            roles[n] = ("output", outputs.index(n))
        elif v.causality == "input":
            roles[n] = ("input", inputs.index(n))
        elif n in params:
            roles[n] = ("param", params.index(n))
        elif n in state:
            roles[n] = ("x0", state.index(n))
        elif n in special:
            roles[n] = (n, 0)
        elif n in estimator:
            roles[n] = ("estimator", estimator.index(n))
        else:
            raise NativeBuildError(f"{md.modelName}: variable {n} has no role in the native "
                                   "runtime")
    return roles, plant, params, inputs, outputs, state


def variables_c(md, module, guid, noop=False):
    """``variables.c``: the value references, types, causalities and start values of the
    model description, and the value reference of each role (``noop``: a slave that does
    nothing, for the bench's floor)."""
    roles, plant, params, inputs, outputs, state = _roles(md, module)
    by_vr = sorted(md.modelVariables, key=lambda v: v.valueReference)
    if [v.valueReference for v in by_vr] != list(range(len(by_vr))):
        raise NativeBuildError(f"{md.modelName}: value references are not 0..n-1")
    vr = {v.name: v.valueReference for v in by_vr}
    def start(v):
        if v.start is None:
            return "0.0"
        value = float(fmi.typed_start(v))
        if not math.isfinite(value):
            return "NAN" if value != value else ("INFINITY" if value > 0 else "-INFINITY")
        return repr(value)

    def ints(name, values):
        return f"static const unsigned {name}[] = {{{', '.join(map(str, values)) or '0'}}};"

    lines = ["/* generated by cosim.fmus.native from the model description; do not edit */",
             *(["#define MODEL_NOOP 1"] if noop else []),
             f'#define MODEL_GUID "{guid}"',
             f"#define N_VARS {len(by_vr)}",
             f"#define N_OUTPUTS {len(outputs)}",
             "static const char VAR_TYPE[] = {" + ", ".join(
                 f"'{fmi.value_type(v)[0]}'" for v in by_vr) + "};",
             "static const char VAR_CAUSALITY[] = {" + ", ".join(
                 "'" + {"parameter": "p", "input": "i", "output": "o",
                        "independent": "t"}.get(v.causality, "l")
                 + "'" for v in by_vr) + "};",
             "static const double VAR_START[] = {" + ", ".join(start(v) for v in by_vr)
             + "};",
             ints("PARAM_VR", [vr[n] for n in params]),
             ints("INPUT_VR", [vr[n] for n in inputs]),
             ints("OUTPUT_VR", [vr[n] for n in outputs])]
    if plant:
        lines.append(ints("X0_VR", [vr[n] for n in state]))
    else:
        for name in CONTROLLER_PARAMETERS + (INPUT_COORDINATES,):
            lines.append(f"#define VR_{name.upper()} {vr.get(name, 0)}")
        choices = input_choices(inputs, module.MEASURED, getattr(module, "VELOCITIES", 0))
        lines.append("static const unsigned CHOICE_IN[2][" + str(len(choices[0])) + "] = {"
                     + ", ".join("{" + ", ".join(map(str, c)) + "}" for c in choices)
                     + "};    /* the inputs of input_coordinates = 0, 1 */")
        estimator = [row[0] for row in getattr(module, "ESTIMATOR", ())]
        lines += [f"#define N_ESTIMATOR {len(estimator)}",      # law, gain, then per entry
                  ints("ESTIMATOR_VR", [vr[n] for n in estimator])]   # hat_0, min, max
    return "\n".join(lines) + "\n"


def model_description(text, guid, model):
    """The pythonfmu FMU's ``modelDescription.xml`` for the native FMU: new GUID (FMI 3.0:
    instantiation token) and generation tool, the C source listed (FMI 2.0: SourceFiles;
    FMI 3.0 lists it in buildDescription.xml only); nothing else changes."""
    root = ET.fromstring(text)
    fmi = 3 if root.get("fmiVersion", "").startswith("3") else 2
    root.set("instantiationToken" if fmi == 3 else "guid", guid)
    root.set("generationTool", TOOL)
    cs = root.find("CoSimulation")
    cs.set("needsExecutionTool", "false")
    if fmi == 2:
        for old in cs.findall("SourceFiles"):
            cs.remove(old)
        files = ET.SubElement(cs, "SourceFiles")
        ET.SubElement(files, "File", name=BINDING[2])
    ET.indent(root, space="\t")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            + ET.tostring(root, encoding="unicode") + "\n")


def build_description(model, fmi=2):
    """``sources/buildDescription.xml`` (the FMI 3.0 build description, which FMI 2.0 tools
    that compile source FMUs read too)."""
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<fmiBuildDescription fmiVersion="3.0">\n'
            f'\t<BuildConfiguration modelIdentifier="{model}">\n'
            '\t\t<SourceFileSet language="C99">\n'
            f'\t\t\t<SourceFile name="{BINDING[fmi]}"/>\n'
            '\t\t</SourceFileSet>\n'
            '\t</BuildConfiguration>\n'
            '</fmiBuildDescription>\n')


def _headers(fmi):
    folder = Path(fmpy.__file__).resolve().parent / "c-code"
    return [folder / h for h in HEADERS[fmi]]


def cross_compiler():
    """The path of the mingw-w64 cross compiler for Windows x64, or None."""
    return shutil.which(MINGW)


def _compile(unzip, build_dir, model, target=None, c_flags=None):
    """fmpy's CMake project for the source FMU in ``unzip``, configured and built quietly:
    for this platform (``target`` None) or, ``target="windows"``, for Windows x64 with the
    mingw-w64 cross compiler, into ``binaries/win64`` (FMI 3.0: ``x86_64-windows``). The
    same project, sources and build type (Release) either way; ``c_flags`` is added to
    CMAKE_C_FLAGS."""
    build_dir.mkdir()
    windows = target == "windows" or (target is None and fmpy.system == "windows")
    options = {} if windows else {"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"}  # libm: sin, ...
    create_cmake_settings(unzip, build_dir, cmake_options=options)
    defines = [f"-DCMAKE_C_FLAGS={c_flags}"] if c_flags else []
    if target == "windows" and fmpy.system != "windows":
        compiler = cross_compiler()
        if compiler is None:
            raise NativeBuildError(f"a Windows binary of {model} needs {MINGW} (Debian: "
                                   "apt-get install gcc-mingw-w64-x86-64)")
        fmi = read_model_description(str(unzip)).fmiVersion[0]
        folder = (unzip / "binaries" / BINARY_DIRS["windows"][int(fmi)]).as_posix()
        # the project enables C++ too, which it does not compile: the C cross compiler
        # stands in, unchecked, so that no mingw C++ compiler is needed
        defines += ["-DCMAKE_SYSTEM_NAME=Windows", "-DCMAKE_SYSTEM_PROCESSOR=AMD64",
                    f"-DCMAKE_C_COMPILER={compiler}", f"-DCMAKE_CXX_COMPILER={compiler}",
                    "-DCMAKE_CXX_COMPILER_WORKS=TRUE", f"-DFMI_TARGET_DIR:STRING={folder}"]
    elif target not in (None, "windows"):
        raise NativeBuildError(f"target {target!r} is not built here (use None or windows)")
    source = Path(fmpy.__file__).resolve().parent / "c-code"
    for cmd in (["cmake", "-S", str(source), "-B", str(build_dir), *defines],
                ["cmake", "--build", str(build_dir), "--target", "install", "--config",
                 "Release"]):
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            tail = (done.stdout + done.stderr).strip().splitlines()[-12:]
            raise NativeBuildError(f"compiling {model} failed: {' '.join(cmd[:2])}:\n"
                                   + "\n".join(tail) + "\n(is a C compiler installed? "
                                   "Debian: apt-get install gcc)")
    if target == "windows":         # the DLL's import library: for linking, not for an FMU
        for lib in (unzip / "binaries").rglob("*.lib"):
            lib.unlink()


_NOTED = []


def _note_no_windows():
    """One line on stderr, once per process: the FMUs are built without Windows binaries."""
    if not _NOTED:
        _NOTED.append(True)
        print(f"idapbc: note: {MINGW} not found: the native FMUs get no Windows binary "
              "(Debian: apt-get install gcc-mingw-w64-x86-64)", file=sys.stderr)


def build_native_fmu(python_fmu, loop, model, out_path, noop=False, fmi=2, windows=None):
    """Compile the native twin of ``python_fmu`` (the pythonfmu FMU of ``model`` in
    ``loop``, FMI version ``fmi``) into ``out_path`` (``noop``: the same interface doing
    nothing). The binary for this platform always; on a platform other than Windows also
    the Windows x64 binary, cross-compiled with mingw-w64: ``windows`` None builds it when
    the cross compiler is found (and notes once on stderr when it is not), True requires
    it, False skips it."""
    if shutil.which("cmake") is None:
        raise NativeBuildError("native FMUs need CMake: pip install cmake (the extra "
                               "[native]) and a C compiler (Debian: apt-get install gcc)")
    md = read_model_description(str(python_fmu))
    with zipfile.ZipFile(python_fmu) as z:
        text = z.read("modelDescription.xml").decode("utf-8")
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, TOOL + text)) + "}"
    out_path = Path(out_path).resolve()
    with tempfile.TemporaryDirectory(dir=out_path.parent, prefix=f".{model}.native") as tmp:
        unzip = Path(tmp) / "fmu"
        src = unzip / "sources"
        src.mkdir(parents=True)
        (unzip / "modelDescription.xml").write_text(model_description(text, guid, model))
        for f in (BINDING[fmi], *WRAPPER):
            shutil.copy(NATIVE_SRC / f, src / f)
        for h in _headers(fmi):
            shutil.copy(h, src / h.name)
        c_model, module_path = sources(loop, model, fmi)[:2]
        shutil.copy(c_model, src / "model.c")
        (src / "variables.c").write_text(variables_c(md, _module(module_path), guid, noop))
        (src / "contract.h").write_text(contract_h())
        (src / "buildDescription.xml").write_text(build_description(model, fmi))
        _compile(unzip, Path(tmp) / "build", model)
        if fmpy.system != "windows" and windows is not False:
            if windows or cross_compiler() is not None:
                _compile(unzip, Path(tmp) / "build-windows", model, target="windows")
            else:
                _note_no_windows()
        partial = out_path.with_name(f".{out_path.name}.part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(unzip.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(unzip).as_posix())
        partial.replace(out_path)
    return out_path
