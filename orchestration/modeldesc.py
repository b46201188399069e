"""What the engine and the exporters read from an FMU's ``modelDescription.xml``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .errors import UavCosimError
from .inputs import check_fmu

# fmi2Integer is a 32-bit signed int (FMI 2.0, section 2.1.2): an Integer parameter holds
# only these values, a larger one would be truncated by the C call that sets it
FMI2_INTEGER_RANGE = (-(2**31), 2**31 - 1)


def read_description(fmu: Path | str, where: str, error: type[UavCosimError] = UavCosimError):
    """fmpy's model description of the FMU ``fmu``; ``error`` naming ``where`` if unreadable.

    The file is checked first (:func:`orchestration.inputs.check_fmu`: a regular file, a
    zip within the archive limits, with a ``modelDescription.xml``), so that fmpy never
    opens a device or inflates a zip bomb; that refusal is an ``InputFileError``.
    """
    from fmpy import read_model_description

    check_fmu(fmu, where)
    try:
        return read_model_description(str(fmu), validate=False)
    except Exception as e:  # noqa: BLE001 - fmpy raises many types for a broken archive
        detail = " ".join(str(e).split())
        raise error(f"{where}: cannot read the FMU {fmu}: {detail}") from None


def read_cosim_description(fmu: Path | str, where: str, error: type[UavCosimError] = UavCosimError):
    """:func:`read_description` of a Co-Simulation FMU; ``error`` naming ``where`` if not."""
    md = read_description(fmu, where, error)
    if md.coSimulation is None:
        raise error(f"{where}: {fmu} is not a Co-Simulation FMU")
    return md


PYTHONFMU_MODULE_FILE = "resources/slavemodule.txt"  # names a PythonFMU's slave module


def check_runnable(
    fmu: Path | str, md, where: str, error: type[UavCosimError] = UavCosimError
) -> None:
    """Refuse a Co-Simulation FMU that this host cannot run, before it is unpacked.

    Refused: no binary for this platform (``binaries/<platform>/<modelIdentifier>.so``),
    a member whose data is corrupt (CRC), or a PythonFMU archive whose slave module is
    missing from ``resources/`` (pythonfmu's binary crashes the host process on that).
    ``md`` is the FMU's model description (:func:`read_cosim_description`).
    """
    import zipfile
    import zlib

    from fmpy import platform, sharedLibraryExtension

    try:
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            bad = z.testzip()
            module = (
                z.read(PYTHONFMU_MODULE_FILE).decode("utf-8", "replace").strip()
                if PYTHONFMU_MODULE_FILE in names
                else None
            )
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError) as e:
        raise error(f"{where}: {fmu}: a corrupt archive: {e}") from None
    if bad is not None:
        raise error(f"{where}: {fmu}: the archive member {bad!r} is corrupt")
    lib = f"binaries/{platform}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
    if lib not in names:
        raise error(f"{where}: {fmu}: no binary for this platform ({lib})")
    if (md.generationTool or "").startswith("PythonFMU"):
        if module is None or f"resources/{module}.py" not in names:
            raise error(
                f"{where}: {fmu}: a PythonFMU archive without its slave module "
                f"({PYTHONFMU_MODULE_FILE} and resources/<module>.py)"
            )


def feedthrough(md) -> dict[str, set[str]]:
    """Output -> the inputs it depends on, from ``ModelStructure/Outputs``.

    An output listed without a ``dependencies`` attribute, or not listed, depends on
    every input (FMI 2.0, section 2.2.8).
    """
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    listed = {u.variable.name: u for u in md.outputs}
    out: dict[str, set[str]] = {}
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        u = listed.get(v.name)
        if u is None or u.dependencies is None:
            out[v.name] = set(inputs)
        else:
            out[v.name] = {d.name for d in u.dependencies if d.causality == "input"}
    return out


def variable_attributes(
    causality: str | None, type_: str, variability: str | None, unit: str | None
) -> dict[str, Any]:
    """The attributes the port checks compare, as one dict (the one shape used everywhere)."""
    return {"causality": causality, "type": type_, "variability": variability, "unit": unit}


def describe_variables(md) -> dict[str, dict[str, Any]]:
    """Name -> {causality, type, variability, unit} of every variable of ``md``."""
    return {
        v.name: variable_attributes(v.causality, v.type, v.variability, v.unit)
        for v in md.modelVariables
    }
