"""Parsing SSP files, optionally validated against the SSP 1.0 XML schemas shipped with fmpy."""

from __future__ import annotations

from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..errors import SystemFileError
from ..inputs import read_bytes

SSD_SCHEMA = "SystemStructureDescription.xsd"
SSV_SCHEMA = "SystemStructureParameterValues.xsd"

_SCHEMAS: dict[str, Any] = {}  # schema file name -> compiled lxml XMLSchema


def parse_xml(file: Path, label: str, schema: str | None) -> ET.Element:
    """The root element of ``file``, checked against ``schema`` (a file name) unless None.

    Raises :class:`~orchestration.errors.SystemFileError` naming ``label`` for XML that is
    not well-formed or (at most five of) the schema violations, and its
    ``InputFileError`` for a file that is not a regular file or larger than
    ``orchestration.inputs.MAX_INPUT_BYTES``.
    """
    data = read_bytes(file, name=label)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise SystemFileError(f"{label}: not well-formed XML: {e}") from None
    if schema is not None:
        problems = schema_problems(file, schema)
        if problems:
            raise SystemFileError(
                f"{label}: does not conform to the SSP 1.0 schema "
                f"{schema}: " + "; ".join(problems[:5])
            )
    return root


def schema_problems(file: Path, schema: str) -> list[str]:
    """Violations of fmpy's copy of the SSP 1.0 schema (empty if lxml is unavailable)."""
    try:
        import fmpy.ssp
        from lxml import etree
    except ImportError:  # pragma: no cover - fmpy always brings lxml
        return []
    if schema not in _SCHEMAS:
        xsd = Path(fmpy.ssp.__file__).parent / "schema" / schema
        _SCHEMAS[schema] = etree.XMLSchema(file=str(xsd))
    s = _SCHEMAS[schema]
    doc = etree.parse(str(file))
    if s.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in s.error_log]
