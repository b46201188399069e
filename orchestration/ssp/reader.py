"""SSP 1.0 import: :func:`read_ssp` (the system, its components and their connections)."""

from __future__ import annotations

import atexit
import json
import shutil
import tempfile
import zipfile
from dataclasses import fields
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..errors import SystemFileError
from ..inputs import check_archive
from ..system import (
    DEFAULT_ALGORITHM,
    DEFAULT_START_TIME,
    DEFAULT_STEP,
    DEFAULT_STOP_TIME,
    Connection,
    Instance,
    OutcomeRules,
    System,
)
from .bindings import read_bindings
from .common import (
    CONNECTOR_KINDS,
    FMU_TYPE,
    OSP_ANNOTATION,
    SSD_NAME,
    TYPES,
    UC_ANNOTATION,
    Variables,
    describe_fmu,
    pretty,
    q,
)
from .context import ReadContext, refuse_other_children
from .schema import SSD_SCHEMA, parse_xml
from .units import Units, read_units, same_unit

ConnectorSpec = tuple[str, str, str | None]  # kind, type, unit of a connector

_TEMP_DIRS: list[str] = []


@atexit.register
def _remove_temp_dirs() -> None:  # pragma: no cover - runs at interpreter exit
    for d in _TEMP_DIRS:
        shutil.rmtree(d, ignore_errors=True)


def read_ssp(
    path: Path | str,
    *,
    extract_to: Path | str | None = None,
    validate: bool = True,
    overrides: dict[str, Any] | None = None,
) -> System:
    """Read an SSP 1.0 archive (or an unpacked one, or a bare ``.ssd``) into a System.

    Parameters
    ----------
    path : path-like
        A ``.ssp`` archive, a folder holding ``SystemStructure.ssd``, or an ``.ssd`` file.
    extract_to : path-like, optional
        Folder to unpack an archive into. By default a temporary folder, removed when the
        interpreter exits; the returned system's FMU paths point into it.
    validate : bool
        Validate the ``.ssd`` and ``.ssv`` files against the SSP 1.0 XML schemas shipped
        with fmpy before reading them.
    overrides : dict, optional
        Experiment values (``step`` [s], ``stop_time`` [s], ``start_time`` [s],
        ``algorithm``) that replace those of the file.

    Returns
    -------
    System
        Instances in the order of ``ssd:Elements``, connections in the order of
        ``ssd:Connections``. Without the project's annotation the algorithm is
        Gauss-Seidel and, without any step in the file, the step is 1 ms.

    Raises
    ------
    SystemFileError
        A malformed file, a dangling or miswired connection, or an SSP feature outside the
        supported core; the message names the file and the element.
    """
    path = Path(path)
    if not path.exists():
        raise SystemFileError(f"{path}: file not found")
    if path.is_dir():
        ssd = path / SSD_NAME
        label = str(ssd)
    elif path.suffix.lower() == ".ssd":
        ssd = path
        label = str(ssd)
    else:
        ssd = _unpack(path, extract_to) / SSD_NAME
        label = f"{path}!{SSD_NAME}"
    if not ssd.exists():
        raise SystemFileError(f"{label}: no {SSD_NAME} in the SSP")
    r = ReadContext(label, ssd)
    root = parse_xml(ssd, label, SSD_SCHEMA if validate else None)
    return _read_root(root, r, str(path), overrides or {}, validate)


def _unpack(path: Path, extract_to: Path | str | None) -> Path:
    """Unpack the archive ``path`` (into a temporary folder by default); return the folder."""
    check_archive(path, None, "an SSP archive (not a zip file)")
    if extract_to is None:
        out = tempfile.mkdtemp(prefix="uavcosim_ssp_")
        _TEMP_DIRS.append(out)
    else:
        out = str(extract_to)
        Path(out).mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            target = Path(out, info.filename).resolve()
            if Path(out).resolve() not in target.parents:
                raise SystemFileError(
                    f"{path}: member {info.filename!r} would be unpacked outside the target folder"
                )
        z.extractall(out)
    return Path(out)


def _read_root(
    root: ET.Element, r: ReadContext, source: str, overrides: dict[str, Any], validate: bool
) -> System:
    """The System of the ``ssd:SystemStructureDescription`` ``root``."""
    system_el, sw = _check_structure(root, r)
    units = read_units(root.find(q("ssd:Units")))
    instances, described, connectors = _read_components(system_el, units, r, sw, validate)
    conns = _read_connections(system_el, connectors, r, sw)
    uc = _uc_annotation(root, r)
    try:
        exp = _experiment(root, uc, overrides)
    except ValueError as e:  # a time or step attribute that is no number
        raise r.err("ssd:DefaultExperiment / uc:System@step", str(e)) from None
    outcome = OutcomeRules()
    meta: dict[str, Any] = {}
    name = root.get("name") or system_el.get("name") or Path(source).stem
    if uc is not None:
        name = uc.get("name", name)
        outcome = _read_outcome(uc, instances, r)
        _read_instance_flags(uc, instances, r)
        meta = _read_meta(uc, r)
    system = System(
        name=name,
        instances=instances,
        connections=conns,
        step=exp["step"],
        stop_time=exp["stop_time"],
        start_time=exp["start_time"],
        algorithm=exp["algorithm"],
        outcome=outcome,
        source=r.label,
        meta=meta,
    )
    system.check_ports(described)
    return system


def _check_structure(root: ET.Element, r: ReadContext) -> tuple[ET.Element, str]:
    """Refuse all but SSP 1.0 with one flat system; return the ``ssd:System`` and its label."""
    if root.tag != q("ssd:SystemStructureDescription"):
        raise r.err(
            pretty(root.tag),
            "the root element must be ssd:SystemStructureDescription (SSP 1.0 namespace)",
        )
    if root.get("version") != "1.0":
        raise r.unsupported(
            "ssd:SystemStructureDescription@version",
            f"SSP version {root.get('version')!r} (only 1.0)",
        )
    if root.find(q("ssd:Enumerations")) is not None:
        raise r.unsupported("ssd:SystemStructureDescription/ssd:Enumerations", "enumerations")
    refuse_other_children(
        root,
        {"ssd:System", "ssd:Units", "ssd:DefaultExperiment", "ssd:Annotations"},
        "ssd:SystemStructureDescription",
        r,
    )
    system_el = root.find(q("ssd:System"))
    if system_el is None:
        raise r.err("ssd:SystemStructureDescription", "no ssd:System")
    sw = f"ssd:System[{system_el.get('name')}]"
    for tag, what in (
        ("ssd:Connectors", "system-level connectors"),
        ("ssd:ParameterBindings", "system-level parameter bindings"),
        ("ssd:SignalDictionaries", "signal dictionaries"),
    ):
        if system_el.find(q(tag)) is not None:
            raise r.unsupported(f"{sw}/{tag}", what)
    refuse_other_children(
        system_el,
        {
            "ssd:Elements",
            "ssd:Connections",
            "ssd:ElementGeometry",
            "ssd:SystemGeometry",
            "ssd:GraphicalElements",
            "ssd:Annotations",
        },
        sw,
        r,
    )
    return system_el, sw


# -- components ---------------------------------------------------------------------------
def _read_components(
    system_el: ET.Element, units: Units, r: ReadContext, sw: str, validate: bool
) -> tuple[dict[str, Instance], dict[str, Variables], dict[str, dict[str, ConnectorSpec]]]:
    """Instances, their FMUs' variables and their connectors, in ``ssd:Elements`` order."""
    described: dict[str, Variables] = {}
    connectors: dict[str, dict[str, ConnectorSpec]] = {}
    instances: dict[str, Instance] = {}
    elements = system_el.find(q("ssd:Elements"))
    if elements is None or not len(elements):
        raise r.err(f"{sw}/ssd:Elements", "the system has no components")
    for comp in elements:
        name, src, cw = _check_component(comp, instances, r, sw)
        fmu = r.resolve(src, f"{cw}@source")
        variables = describe_fmu(fmu, f"{r.label}: {cw}")
        described[name] = variables
        refuse_other_children(
            comp,
            {"ssd:Connectors", "ssd:ElementGeometry", "ssd:ParameterBindings", "ssd:Annotations"},
            cw,
            r,
        )
        connectors[name] = _read_connectors(comp, variables, units, r, cw)
        params = read_bindings(comp, variables, units, r, cw, validate)
        instances[name] = Instance(name, fmu=fmu, parameters=params)
    return instances, described, connectors


def _check_component(
    comp: ET.Element, instances: dict[str, Instance], r: ReadContext, sw: str
) -> tuple[str, str, str]:
    """Refuse all but a named Co-Simulation FMU component; return name, source, label."""
    tag = pretty(comp.tag)
    if tag == "ssd:System":
        raise r.unsupported(f"{sw}/ssd:Elements/ssd:System[{comp.get('name')}]", "a nested system")
    if tag == "ssd:SignalDictionaryReference":
        raise r.unsupported(
            f"{sw}/ssd:Elements/{tag}[{comp.get('name')}]", "a signal dictionary reference"
        )
    if tag != "ssd:Component":
        raise r.unsupported(f"{sw}/ssd:Elements/{tag}", f"the element {tag}")
    name = comp.get("name")
    cw = f"{sw}/ssd:Component[{name}]"
    if not name:
        raise r.err(cw, "missing attribute 'name'")
    if name in instances:
        raise r.err(cw, f"a second component named {name!r}")
    if "." in name:
        raise r.err(
            cw, "a component name must not contain '.' (instance.variable names would be ambiguous)"
        )
    ctype = comp.get("type", FMU_TYPE)
    if ctype != FMU_TYPE:
        raise r.unsupported(f"{cw}@type", f"a component of type {ctype!r} (only {FMU_TYPE})")
    impl = comp.get("implementation", "any")
    if impl not in ("any", "CoSimulation"):
        raise r.unsupported(f"{cw}@implementation", f"implementation {impl!r}")
    src = comp.get("source")
    if not src:
        raise r.err(cw, "missing attribute 'source'")
    return name, src, cw


def _read_connectors(
    comp: ET.Element, variables: Variables, units: Units, r: ReadContext, cw: str
) -> dict[str, ConnectorSpec]:
    """Connector name -> (kind, type, unit), each checked against the FMU variable."""
    out: dict[str, ConnectorSpec] = {}
    el = comp.find(q("ssd:Connectors"))
    if el is None:
        return out
    for c in el:
        if pretty(c.tag) != "ssd:Connector":
            raise r.unsupported(f"{cw}/ssd:Connectors/{pretty(c.tag)}", "the element")
        name, kind = c.get("name"), c.get("kind")
        w = f"{cw}/ssd:Connectors/ssd:Connector[{name}]"
        if kind not in CONNECTOR_KINDS:
            raise r.unsupported(f"{w}@kind", f"a connector of kind {kind!r}")
        v = variables.get(name) if name is not None else None
        if name is None or v is None:
            raise r.err(w, f"the FMU {comp.get('source')} has no variable {name!r}")
        if v["causality"] != kind:
            raise r.err(w, f"kind {kind!r} but the FMU variable is an {v['causality']}")
        vtype, unit = _connector_type(c, r, w)
        if vtype is not None and vtype != v["type"]:
            raise r.err(w, f"type {vtype} but the FMU variable is {v['type']}")
        if not same_unit(unit, v["unit"], units):
            raise r.unsupported(
                w, f"unit conversion (connector unit {unit!r}, FMU unit {v['unit']!r})"
            )
        out[name] = (kind, v["type"], unit or v["unit"])
    return out


def _connector_type(c: ET.Element, r: ReadContext, w: str) -> tuple[str | None, str | None]:
    """Type and unit of the ``ssc:<type>`` child of a connector (None, None if absent)."""
    vtype, unit = None, None
    for t in c:
        tag = pretty(t.tag)
        if tag in ("ssd:ConnectorGeometry", "ssd:Annotations"):
            continue
        if tag in ("ssc:Enumeration", "ssc:Binary"):
            raise r.unsupported(w, f"a connector of type {tag}")
        if tag not in (f"ssc:{x}" for x in TYPES):
            raise r.unsupported(f"{w}/{tag}", "the element")
        vtype = tag.split(":")[1]
        unit = t.get("unit")
    return vtype, unit


# -- connections --------------------------------------------------------------------------
_TRANSFORMATIONS = (
    "ssc:LinearTransformation",
    "ssc:BooleanMappingTransformation",
    "ssc:IntegerMappingTransformation",
    "ssc:EnumerationMappingTransformation",
)
_CONNECTION_KEYS = ("startElement", "startConnector", "endElement", "endConnector")


def _read_connections(
    system_el: ET.Element, connectors: dict[str, dict[str, ConnectorSpec]], r: ReadContext, sw: str
) -> list[Connection]:
    """The ``ssd:Connections`` in order: component output -> input, one source per input."""
    conns: list[Connection] = []
    el = system_el.find(q("ssd:Connections"))
    if el is None:
        return conns
    sources: dict[tuple[str, str], Connection] = {}
    for i, c in enumerate(el):
        a = {k: c.get(k) for k in _CONNECTION_KEYS}
        w = (
            f"{sw}/ssd:Connections/ssd:Connection[{i}] ({a['startElement']}."
            f"{a['startConnector']} -> {a['endElement']}.{a['endConnector']})"
        )
        for key in ("startElement", "endElement"):
            if not a[key]:
                raise r.unsupported(w, f"a connection to a system-level connector (no {key})")
        _check_connection_children(c, r, w)
        src, src_var, src_spec = _connection_end(
            connectors, a["startElement"], a["startConnector"], "output", r, w
        )
        dst, dst_var, dst_spec = _connection_end(
            connectors, a["endElement"], a["endConnector"], "input", r, w
        )
        if c.get("suppressUnitConversion") not in (None, "false") or (
            src_spec[2] and dst_spec[2] and src_spec[2] != dst_spec[2]
        ):
            raise r.unsupported(w, f"unit conversion ({src_spec[2]!r} -> {dst_spec[2]!r})")
        seen = sources.get((dst, dst_var))
        if seen is not None:
            raise r.err(
                w, f"input {dst}.{dst_var} already has the source {seen.src}.{seen.src_var}"
            )
        conn = Connection(src, src_var, dst, dst_var)
        sources[(dst, dst_var)] = conn
        conns.append(conn)
    return conns


def _check_connection_children(c: ET.Element, r: ReadContext, w: str) -> None:
    """Refuse transformations and any other child but geometry and annotations."""
    for child in c:
        tag = pretty(child.tag)
        if tag in ("ssd:ConnectionGeometry", "ssd:Annotations"):
            continue
        if tag in _TRANSFORMATIONS:
            raise r.unsupported(f"{w}/{tag}", "a connection transformation")
        raise r.unsupported(f"{w}/{tag}", "the element")


def _connection_end(
    connectors: dict[str, dict[str, ConnectorSpec]],
    elem: str | None,
    conn: str | None,
    want: str,
    r: ReadContext,
    w: str,
) -> tuple[str, str, ConnectorSpec]:
    """Component, connector and spec of one end; it must be a Real of kind ``want``."""
    if elem is None or elem not in connectors:
        raise r.err(w, f"no component named {elem!r}; known: {sorted(connectors)}")
    spec = connectors[elem].get(conn) if conn is not None else None
    if conn is None or spec is None:
        raise r.err(w, f"component {elem!r} has no connector {conn!r}")
    if spec[0] != want:
        raise r.err(w, f"{elem}.{conn} is a connector of kind {spec[0]!r}, expected {want!r}")
    if spec[1] != "Real":
        raise r.unsupported(w, f"a connection of type {spec[1]} (only Real)")
    return elem, conn, spec


# -- experiment and the project's annotation ----------------------------------------------
def _experiment(
    root: ET.Element, uc: ET.Element | None, overrides: dict[str, Any]
) -> dict[str, Any]:
    """step [s], start_time [s], stop_time [s] and algorithm: overrides, file, defaults."""
    step, start, stop = _read_default_experiment(root)
    uc_step = uc.get("step") if uc is not None else None
    if uc_step is not None:
        step = float(uc_step)
    exp: dict[str, Any] = {
        "step": step if step is not None else DEFAULT_STEP,
        "start_time": start if start is not None else DEFAULT_START_TIME,
        "stop_time": stop if stop is not None else DEFAULT_STOP_TIME,
        "algorithm": uc.get("algorithm", DEFAULT_ALGORITHM)
        if uc is not None
        else DEFAULT_ALGORITHM,
    }
    exp.update(overrides)
    return exp


def _read_default_experiment(root: ET.Element) -> tuple[float | None, float | None, float | None]:
    """step (OSP annotation), startTime and stopTime [s] of ``ssd:DefaultExperiment``."""
    exp = root.find(q("ssd:DefaultExperiment"))
    if exp is None:
        return None, None, None
    start_text, stop_text = exp.get("startTime"), exp.get("stopTime")
    start = float(start_text) if start_text else None
    stop = float(stop_text) if stop_text else None
    step = None
    ann = exp.find(q("ssd:Annotations"))
    for a in ann if ann is not None else []:
        if a.get("type") == OSP_ANNOTATION:
            fs = a.find(f"{q('osp:Algorithm')}/{q('osp:FixedStepAlgorithm')}")
            base_step = fs.get("baseStepSize") if fs is not None else None
            if base_step:
                step = float(base_step)
    return step, start, stop


def _uc_annotation(root: ET.Element, r: ReadContext) -> ET.Element | None:
    """The project's ``uc:System`` annotation, or None if the file has none."""
    ann = root.find(q("ssd:Annotations"))
    for a in ann if ann is not None else []:
        if a.get("type") == UC_ANNOTATION:
            uc = a.find(q("uc:System"))
            if uc is None or uc.get("format") != "1":
                raise r.err(
                    "ssd:Annotations/ssc:Annotation[org.uavcosim]", "expected uc:System format='1'"
                )
            if uc.get("algorithm") not in (None, "gauss-seidel", "jacobi"):
                raise r.err(
                    "ssd:Annotations/uc:System@algorithm",
                    f"unknown algorithm {uc.get('algorithm')!r}",
                )
            return uc
    return None


def _read_outcome(uc: ET.Element, instances: dict[str, Instance], r: ReadContext) -> OutcomeRules:
    """The crash rules of ``uc:Outcome`` (the defaults without that element); a named
    instance must be a component of the system."""
    oc = uc.find(q("uc:Outcome"))
    if oc is None:
        return OutcomeRules()
    kw: dict[str, Any] = {}
    for f in fields(OutcomeRules):
        text = oc.get(f.name)
        if text is None:
            continue
        where = f"ssd:Annotations/uc:Outcome@{f.name}"
        if f.name == "instance":
            if text not in instances:
                raise r.err(where, f"{text!r} is not a component; known: {sorted(instances)}")
            kw[f.name] = text
            continue
        try:
            kw[f.name] = float(text)
        except ValueError:
            raise r.err(where, f"expected a number, got {text!r}") from None
    return OutcomeRules(**kw)


def _read_instance_flags(uc: ET.Element, instances: dict[str, Instance], r: ReadContext) -> None:
    """Set ``require_all_inputs`` of the instances named by ``uc:Instance`` elements."""
    for ie in uc.findall(q("uc:Instance")):
        name = ie.get("name")
        inst = instances.get(name) if name is not None else None
        if inst is None:
            raise r.err(f"ssd:Annotations/uc:Instance[{name}]", "no component of that name")
        inst.require_all_inputs = ie.get("require_all_inputs") == "true"


def _read_meta(uc: ET.Element, r: ReadContext) -> dict[str, Any]:
    """The JSON of ``uc:Meta`` (empty without that element or text)."""
    me = uc.find(q("uc:Meta"))
    if me is None or not me.text:
        return {}
    try:
        meta: dict[str, Any] = json.loads(me.text)
    except json.JSONDecodeError as e:
        raise r.err("ssd:Annotations/uc:Meta", f"not valid JSON: {e}") from None
    return meta
