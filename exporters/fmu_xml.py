"""The FMI 2.0 modelDescription.xml of an exported body (written from the FmuLayout variable table)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from hexsitl.exporters.fmu_model import UNITS, FmuLayout

#: log categories the C wrapper uses (fmi2SetDebugLogging accepts exactly these)
LOG_CATEGORIES = {
    "logStatusError": "errors: bad calls, rejected values, failed steps",
    "logStatusDiscard": "discarded calls: out-of-range commands, non-finite derivatives",
    "logStatusWarning": "warnings",
    "logInfo": "informational messages (only with debug logging on)",
}


@dataclass(frozen=True)
class DescriptionInfo:
    """The header facts of a modelDescription.

    Attributes:
        model_identifier: C identifier, also the name of binaries/<platform>/<id>.so.
        model_name, description, guid, version: as in the XML header.
        co_simulation, model_exchange: which interfaces the FMU carries.
        dt: internal (Co-Simulation) step, s; communication steps must be multiples of it.
        sources: C files under sources/ (for rebuilding the binary).
        stop_time: DefaultExperiment stop time (s).
    """

    model_identifier: str
    model_name: str
    description: str
    guid: str
    version: str
    co_simulation: bool
    model_exchange: bool
    dt: float
    sources: tuple
    stop_time: float = 5.0


def _num(value: float) -> str:
    return repr(float(value))


def _interface(root, tag: str, info: DescriptionInfo, extra: dict):
    attrs = {"modelIdentifier": info.model_identifier, "needsExecutionTool": "false",
             "canBeInstantiatedOnlyOncePerProcess": "false",
             "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "true",
             "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"}
    attrs.update(extra)
    element = ET.SubElement(root, tag, attrs)
    files = ET.SubElement(element, "SourceFiles")
    for name in info.sources:
        if name.endswith(".c"):
            ET.SubElement(files, "File", {"name": name})


def _variable(parent, v):
    attrs = {"name": v.name, "valueReference": str(v.vr)}
    if v.description:
        attrs["description"] = v.description
    attrs["causality"] = v.causality
    attrs["variability"] = v.variability
    if v.initial is not None and v.causality != "input":
        attrs["initial"] = v.initial
    sv = ET.SubElement(parent, "ScalarVariable", attrs)
    real = {}
    if v.unit is not None:
        real["unit"] = v.unit
    if v.min is not None:
        real["min"] = _num(v.min)
    if v.max is not None:
        real["max"] = _num(v.max)
    if v.derivative_of is not None:
        real["derivative"] = str(v.derivative_of + 1)  # 1-based ScalarVariable index
    if v.start is not None:
        real["start"] = _num(v.start)
    ET.SubElement(sv, "Real", real)


def model_description(layout: FmuLayout, info: DescriptionInfo) -> str:
    """modelDescription.xml text for `layout` (value reference = index - 1 of each variable)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": info.model_name, "guid": info.guid,
        "description": info.description, "generationTool": f"hexsitl {info.version}",
        "version": info.version, "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0"})
    if info.model_exchange:
        _interface(root, "ModelExchange", info, {"completedIntegratorStepNotNeeded": "true"})
    if info.co_simulation:
        _interface(root, "CoSimulation", info, {
            "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false"})
    units = ET.SubElement(root, "UnitDefinitions")
    used = sorted({v.unit for v in layout.variables if v.unit is not None})
    for name in used:
        unit = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
    logs = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(logs, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": _num(info.stop_time),
                                              "stepSize": _num(info.dt)})
    variables = ET.SubElement(root, "ModelVariables")
    for v in layout.variables:
        _variable(variables, v)
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    for v in layout.variables:
        if v.causality == "output":
            ET.SubElement(outputs, "Unknown", {"index": str(v.vr + 1)})
    derivs = [v for v in layout.variables if v.derivative_of is not None]
    if derivs:
        el = ET.SubElement(structure, "Derivatives")
        for v in derivs:
            ET.SubElement(el, "Unknown", {"index": str(v.vr + 1)})
    initial = [v for v in layout.variables
               if v.initial == "calculated" and v.causality in ("output", "local")]
    if initial:
        el = ET.SubElement(structure, "InitialUnknowns")
        for v in initial:
            ET.SubElement(el, "Unknown", {"index": str(v.vr + 1)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


__all__ = ["DescriptionInfo", "LOG_CATEGORIES", "model_description"]
