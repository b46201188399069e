"""Controller choice and loop preparation shared by ``run``, ``export`` and ``compare``."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

from ..errors import UavCosimError
from ..registry import CONTROLLERS, LOOP_MODELS, SENSOR_MODEL, available_models, get_model
from ..uav.tracks import DEFAULT_TRACK, get_track


def resolve_controller(name: str, fmu_dir: Path) -> tuple[Path, str | None]:
    """Map a ``--controller`` value to an FMU.

    Parameters
    ----------
    name : str
        A registered controller key (``pid``, ``qanftc``, ``sosmc``; any case), the
        path of a user ``.fmu`` file, or of a controller file (``.py``, built into
        ``fmu_dir/own/`` when it changed: :mod:`.own_controller`).
    fmu_dir : pathlib.Path
        Where the project's FMUs are built.

    Returns
    -------
    (pathlib.Path, str or None)
        The FMU path and the project model to build (``None`` for a user FMU).

    Raises
    ------
    UavCosimError
        Unknown name, a controller missing from this checkout, a user FMU that does
        not exist or cannot be an FMU (:func:`orchestration.inputs.check_fmu`), or a
        controller file that cannot be built (one line naming it).
    """
    key = name.lower()
    if key in CONTROLLERS:
        model = CONTROLLERS[key]
        if model not in available_models():
            raise UavCosimError(
                f"--controller {name}: the {model} controller is not part of this version yet"
            )
        return fmu_dir / get_model(model).fmu_file, model
    path = Path(name)
    from .own_controller import controller_fmu, is_controller_file

    if is_controller_file(path):
        return controller_fmu(path, fmu_dir, "--controller"), None
    if path.suffix.lower() != ".fmu":
        raise UavCosimError(
            f"--controller: unknown controller {name!r}; use one of "
            f"{', '.join(sorted(CONTROLLERS))}, the path of an .fmu file or of a "
            "controller file (.py)"
        )
    if not path.exists():
        raise UavCosimError(f"--controller: FMU file not found: {path}")
    from ..inputs import check_fmu

    check_fmu(path, "--controller")
    return path, None


def prepare_loop(
    controllers: Iterable[tuple[Path, str | None]],
    fmu_dir: Path,
    what: str,
    progress: Callable[[str], None] | None = None,
    track: str = DEFAULT_TRACK,
) -> None:
    """Get the closed loop's FMUs built and every user controller checked.

    Builds (when missing or stale) the reference, injector and plant FMUs and the project
    controllers among ``controllers``; then refuses a user controller FMU that does not
    honour the controller port contract.

    Parameters
    ----------
    controllers : iterable of (pathlib.Path, str or None)
        Results of :func:`resolve_controller`.
    fmu_dir : pathlib.Path
        Where the project's FMUs are built.
    what : str
        Prefix of the refusal message (``"--controller"``, ``"compare:"``).
    progress : callable, optional
        Receives one line per FMU being built.
    track : str
        The track flown (the realistic one also needs the Sensor FMU).

    Raises
    ------
    UavCosimError
        A build failed or a user FMU is off the contract (the message holds the diff).
    """
    from ..build import ensure_fmus
    from ..contract import require_controller_contract

    controllers = list(controllers)
    models = list(LOOP_MODELS) + [model for _, model in controllers if model]
    if get_track(track).sensor:
        models.append(SENSOR_MODEL)
    ensure_fmus(models, fmu_dir, progress=progress)
    for path, model in controllers:
        if model is None:
            require_controller_contract(path, what)


def controller_variables(path: Path, model: str | None) -> set[str] | None:
    """The variable names of a user controller FMU (``None`` for a project controller,
    which declares every parameter a track sets)."""
    if model is not None:
        return None
    from ..modeldesc import read_description

    return {v.name for v in read_description(path, "--controller").modelVariables}
