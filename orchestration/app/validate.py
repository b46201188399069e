"""``uavcosim validate``: fmpy validation and the port-contract check of FMU files."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import UavCosimError
from ..registry import ROLE_OF_MODEL, available_models


@dataclass(frozen=True)
class FmuCheck:
    """The verdict on one FMU file.

    Attributes
    ----------
    path : pathlib.Path
        The FMU file.
    model : str
        Its model name.
    role : str
        The role its contract is checked against (``controller`` for unknown models).
    problems : list of str
        fmpy validation problems.
    diff : list of str
        Differences from the role's port contract.
    """

    path: Path
    model: str
    role: str
    problems: list[str]
    diff: list[str]

    @property
    def ok(self) -> bool:
        """No validation problem and no contract difference."""
        return not self.problems and not self.diff


def project_fmus(fmu_dir: Path, note: Callable[[str], None] | None = None) -> list[Path]:
    """Every project FMU in ``fmu_dir``, built first when missing or stale."""
    from ..build import ensure_fmus

    return list(ensure_fmus(available_models(), fmu_dir, progress=note).values())


def check_fmus(paths: Sequence[Path]) -> Iterator[FmuCheck]:
    """Validate ``paths`` one by one (a generator, so that callers report as it goes).

    Parameters
    ----------
    paths : sequence of pathlib.Path
        FMU files.

    Yields
    ------
    FmuCheck
        One per file, in order.

    Raises
    ------
    UavCosimError
        A file that does not exist, cannot be an FMU (not a regular file, not a zip, a
        zip bomb, no ``modelDescription.xml``) or whose model description cannot be read.
    """
    from ..build import validate_fmu_file
    from ..contract import contract_diff
    from ..modeldesc import read_description

    for p in paths:
        if not p.exists():
            raise UavCosimError(f"validate: FMU file not found: {p}")
        model = read_description(p, "validate").modelName  # refuses what is no FMU
        problems = validate_fmu_file(p)
        role = ROLE_OF_MODEL.get(model, "controller")
        yield FmuCheck(p, model, role, problems, contract_diff(p, role))
