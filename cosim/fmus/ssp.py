"""Export a scenario's closed loop as an SSP 1.0 package (``idapbc export-ssp``).

The package holds ``SystemStructure.ssd`` (the two components, their connectors and the
connections), the FMUs under ``resources/``, the scenario's parameter values as an SSV
parameter set (``resources/<scenario>.ssv``, names ``plant.A``, ``controller.K`` ...), bound
to the system and also inline on each component (some readers only read one of the two),
and a default experiment. :func:`validate_ssd` checks the .ssd against the SSP 1.0 schema
shipped with fmpy.

The FMUs under ``resources/`` carry the scenario too: their modelDescription.xml has the
scenario's values as the parameters' start values (:func:`with_start_values`; every other
byte of the model description and every other file of the FMU unchanged), and the slaves
take their start values from it (``fmu_src/fmu_common.py``, ``fmu_starts.py``). So a tool
that ignores the parameter bindings (the ecos binary without ``--parameterSet``, fmpy's
``simulate_ssp`` without ``parameter_set``) still runs the scenario, not the nominal plant.
"""
import io
import re
import zipfile
from pathlib import Path
from xml.etree import ElementTree
from xml.etree.ElementTree import Element, SubElement, register_namespace, tostring
from xml.sax.saxutils import unescape

import fmpy.ssp

from cosim.core.fmi import FMI2_TYPE, model_description, parse_start, start_text, value_type

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
for _prefix, _uri in NS.items():
    register_namespace(_prefix, _uri)


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def _parameter_set(name, parameters, parent=None):
    """An ``ssv:ParameterSet`` of ``[(name, type, value)]``, under ``parent`` if given."""
    attrs = {"version": "1.0", "name": name}
    tag = _q("ssv", "ParameterSet")
    ps = Element(tag, attrs) if parent is None else SubElement(parent, tag, attrs)
    params = SubElement(ps, _q("ssv", "Parameters"))
    for pname, typ, value in parameters:
        p = SubElement(params, _q("ssv", "Parameter"), name=pname)
        SubElement(p, _q("ssv", typ), value=start_text(typ, value))
    return ps


def build_ssd(scenario, fmus, run="adaptive", step=None):
    """``(ssd_xml_bytes, ssv_xml_bytes)`` for the closed loop of ``scenario``."""
    loop = scenario.loop
    values = loop.parameters(scenario, run, fmus)
    root = Element(_q("ssd", "SystemStructureDescription"), version="1.0",
                   name=scenario.name, generationTool="adaptive-idapbc")
    system = SubElement(root, _q("ssd", "System"), name=loop.system,
                        description=scenario.title or scenario.name)
    elements = SubElement(system, _q("ssd", "Elements"))
    qualified = []
    for comp, fmu in loop.components.items():
        md = model_description(fmus[fmu])
        c = SubElement(elements, _q("ssd", "Component"), name=comp,
                       source=f"resources/{fmu}.fmu", type="application/x-fmu-sharedlibrary")
        connectors = SubElement(c, _q("ssd", "Connectors"))
        variables = {v.name: v for v in md.modelVariables}
        for v in md.modelVariables:
            if v.causality in ("input", "output") or v.name in values[comp]:
                kind = v.causality if v.causality in ("input", "output") else "parameter"
                con = SubElement(connectors, _q("ssd", "Connector"), name=v.name, kind=kind)
                t = SubElement(con, _q("ssc", value_type(v)))
                if value_type(v) == "Real" and v.unit:
                    t.set("unit", v.unit)
        params = [(n, value_type(variables[n]), val) for n, val in values[comp].items()]
        qualified += [(f"{comp}.{n}", t, val) for n, t, val in params]
        bindings = SubElement(c, _q("ssd", "ParameterBindings"))
        binding = SubElement(bindings, _q("ssd", "ParameterBinding"))
        inline = SubElement(binding, _q("ssd", "ParameterValues"))
        _parameter_set(scenario.name, params, parent=inline)
    connections = SubElement(system, _q("ssd", "Connections"))
    for src, dst in loop.connections:
        (sc, sv), (dc, dv) = src.split("."), dst.split(".")
        SubElement(connections, _q("ssd", "Connection"), startElement=sc, startConnector=sv,
                   endElement=dc, endConnector=dv)
    # SSD 1.0 element order: System, Enumerations, Units, DefaultExperiment
    SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0",
               stopTime=repr(float(scenario.stop)))
    ssv_root = _parameter_set(scenario.name, qualified)
    head = b'<?xml version="1.0" encoding="UTF-8"?>\n'
    return head + tostring(root), head + tostring(ssv_root)


def export_ssp(scenario, path, fmus, run="adaptive"):
    """Write the SSP package to ``path``; returns the path.

    Each FMU under ``resources/`` has the scenario's parameter values of its component as
    start values (:func:`with_start_values`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    loop = scenario.loop
    ssd, ssv = build_ssd(scenario, fmus, run)
    starts = _start_values_by_model(loop, loop.parameters(scenario, run, fmus))
    tmp = path.with_suffix(path.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr(f"resources/{scenario.name}.ssv", ssv)
        for model, values in starts.items():
            info = zipfile.ZipInfo.from_file(fmus[model], f"resources/{model}.fmu")
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, with_start_values(fmus[model], values))
    tmp.replace(path)
    return path


def _start_values_by_model(loop, values):
    """``{model: {parameter: value}}`` from ``{component: {parameter: value}}``; a model
    used by several components must get the same values from all of them (one FMU file)."""
    out = {}
    for comp, model in loop.components.items():
        if model in out and out[model] != values[comp]:
            raise ValueError(f"components of model {model} need different start values; "
                             "one FMU file cannot carry both")
        out[model] = dict(values[comp])
    return out


# -- the scenario's values as the FMUs' start values ----------------------------------------
#: Variable elements whose ``start`` attribute holds the value: FMI 2.0 (the child of
#: ScalarVariable) and FMI 3.0 (the variable element itself).
_TYPED = FMI2_TYPE
_TAG = re.compile(r"<(/?)([A-Za-z_][\w.-]*)((?:\s+[^\s=/>]+\s*=\s*(?:\"[^\"]*\"|'[^']*'))*)"
                  r"\s*(/?)>")
_ATTR = re.compile(r"([^\s=/>]+)\s*=\s*(\"[^\"]*\"|'[^']*')")


def _same_start(typ, old, new):
    """True when start text ``old`` already means ``new`` (e.g. "0" and "0.0" for a Real)."""
    try:
        return start_text(typ, parse_start(typ, old)) == new
    except ValueError:
        return False


def _attributes(text):
    return {name: unescape(quoted[1:-1], {"&quot;": '"', "&apos;": "'"})
            for name, quoted in _ATTR.findall(text)}


def rewrite_start_values(xml, values):
    """The model description ``xml`` (bytes, FMI 2.0 or 3.0) with ``{parameter: typed
    value}`` as start values; only those ``start`` attributes change, every other byte stays.

    Raises ValueError when a name is not a parameter of the model description, or when the
    result, parsed again, differs from the original in anything but those start values.
    """
    text = xml.decode("utf-8")
    pending = dict(values)
    edits = []                                   # (start, end, replacement) in ``text``
    in_variables, current = False, None          # current: FMI 2.0 ScalarVariable attributes
    for m in _TAG.finditer(text):
        closing, tag, attrs, _ = m.groups()
        if tag == "ModelVariables":
            in_variables = not closing
            continue
        if not in_variables or closing:
            if closing and tag == "ScalarVariable":
                current = None
            continue
        if tag == "ScalarVariable":
            current = _attributes(attrs)
            continue
        if tag not in _TYPED:
            continue
        owner = current if current is not None else _attributes(attrs)
        name = owner.get("name")
        if owner.get("causality") != "parameter" or name not in pending:
            continue
        new = start_text(_TYPED[tag], pending.pop(name))
        start = re.search(r'(\sstart\s*=\s*)("[^"]*"|\'[^\']*\')', attrs)
        base = m.start(3)
        if start is None:                        # no start yet: add one after the tag name
            edits.append((base, base, f' start="{new}"'))
        elif not _same_start(_TYPED[tag], start.group(2)[1:-1], new):
            edits.append((base + start.start(2), base + start.end(2), f'"{new}"'))
    if pending:
        raise ValueError(f"not parameters of the model description: {', '.join(pending)}")
    for begin, end, replacement in reversed(edits):
        text = text[:begin] + replacement + text[end:]
    out = text.encode("utf-8")
    _check_rewrite(xml, out, values)
    return out


def _check_rewrite(before, after, values):
    """Refuse a rewrite whose parsed result differs from ``before`` in anything but the
    start values of ``values``, or does not carry them."""
    old, new = ElementTree.fromstring(before), ElementTree.fromstring(after)
    seen = set()
    owner = None
    for a, b in zip(old.iter(), new.iter(), strict=True):
        if a.tag != b.tag or (a.text or "").strip() != (b.text or "").strip():
            raise ValueError(f"rewriting the start values changed element {a.tag}")
        if a.tag == "ScalarVariable":
            owner = b
        named = b if a.tag in _TYPED and b.get("name") is not None else owner
        target = (a.tag in _TYPED and named is not None
                  and named.get("causality") == "parameter" and named.get("name") in values)
        diff = {k for k in set(a.attrib) | set(b.attrib) if a.get(k) != b.get(k)}
        if target:
            name = named.get("name")
            if not _same_start(_TYPED[a.tag], b.get("start", ""),
                               start_text(_TYPED[a.tag], values[name])):
                raise ValueError(f"start value of {name} not written")
            seen.add(name)
            diff.discard("start")
        if diff:
            raise ValueError(f"rewriting the start values changed {sorted(diff)} of {a.tag}")
    if seen != set(values):
        raise ValueError(f"start values not written: {', '.join(sorted(set(values) - seen))}")


def with_start_values(fmu, values):
    """The bytes of FMU file ``fmu`` with ``{parameter: typed value}`` as start values in its
    modelDescription.xml; every other member byte-identical (same names, order, dates,
    attributes and compression method)."""
    out = io.BytesIO()
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = rewrite_start_values(data, values)
            dst.writestr(info, data)
    return out.getvalue()


def _validate(xml_bytes, schema_name):
    from lxml import etree  # the extra [interop]: only SSP validation needs it

    schema_dir = Path(fmpy.ssp.__file__).parent / "schema"
    schema = etree.XMLSchema(etree.parse(str(schema_dir / schema_name)))
    doc = etree.fromstring(xml_bytes)
    return [] if schema.validate(doc) else [str(e) for e in schema.error_log]


def validate_ssd(xml_bytes):
    """Errors of an .ssd against the SSP 1.0 schema (fmpy's copy); empty when valid."""
    return _validate(xml_bytes, "SystemStructureDescription.xsd")


def validate_ssv(xml_bytes):
    """Errors of an .ssv against the SSP 1.0 parameter-values schema; empty when valid."""
    return _validate(xml_bytes, "SystemStructureParameterValues.xsd")
