"""Simulation units the master steps: an FMU through fmpy, or a pure component in-process.

Both implement :class:`Unit`, so that the same algorithm runs the FMUs and, for the
benchmark and quick studies, the same component code without FMI.
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import json
import os
import re
import shutil
import sys
import tempfile
import threading
from collections import OrderedDict, deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from ..errors import FmuCallError, UavCosimError
from ..modeldesc import describe_variables, feedthrough, variable_attributes

if TYPE_CHECKING:
    from components.common.component import Component

    from ..system import System

Setter = Callable[[list[float]], None]  # values in the order of the indices it was made for


class Unit(Protocol):
    """What the master needs of one simulation unit (call order: ``instantiate`` ->
    ``set_parameters`` -> ``initialize`` -> (``input_setter``/``get_outputs``/``do_step``)*
    -> ``terminate`` -> ``free`` -> ``unload``)."""

    name: str
    inputs: list[str]
    outputs: list[str]
    depends: dict[str, set[str]]  # output -> inputs with direct feedthrough
    messages: deque[str]

    def instantiate(self) -> None: ...
    def set_parameters(self, values: dict[str, Any]) -> None: ...
    def initialize(self, t0: float, stop: float | None) -> None: ...
    def input_setter(self, indices: Sequence[int]) -> Setter: ...
    def get_outputs(self) -> list[float]: ...
    def do_step(self, t: float, h: float) -> None: ...
    def terminate(self) -> None: ...
    def free(self) -> None: ...
    def unload(self) -> None: ...
    def describe(self) -> dict[str, dict[str, Any]]: ...


# fmpy's logger proxy keeps ONE Python logger for the whole process, so every instance
# logs through the same function; messages are routed back to their unit by the
# componentEnvironment token each unit registers.
_ROUTES: dict[int, deque] = {}
_TOKENS = itertools.count(1)
_LOGGER = None


def _route(env, instance_name, status, category, message):
    text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
    target = _ROUTES.get(env or 0)
    if target is not None:
        target.append(text)


def _logger_callback(logger_type):
    global _LOGGER
    if _LOGGER is None:
        _LOGGER = logger_type(_route)
    return _LOGGER


# == pythonfmu instances: reuse, failed instances, process exit ==========================
#
# pythonfmu 0.7.0's binary (PySlaveInstance.cpp) leaks at every fmi2Instantiate (the class
# lookup's MRO list and strings, about 1 KB; a sys.path entry and a namespace reference,
# both repaired by components/common/fmi_slave.py) and re-executes the entry module. The
# project's own FMUs are therefore instantiated once per (FMU, instance name) and process,
# and reused through fmi2Reset, which makes a fresh slave object and leaks nothing: a
# freed unit hands its reset instance to _POOL, the next unit of that FMU and name takes it.
#
# After a failed call, pythonfmu has already released its references to the slave
# (handle_py_exception) and fmi2FreeInstance releases them again. The project's slaves
# give them back first for hosts that free them, but a slave can raise outside those
# methods (a patched do_step): so no failed pythonfmu instance is called again (no
# terminate, no reset, no free, its library stays loaded), and _FAILED keeps what its C++
# side points to (the callbacks) alive. That costs one slave object per failed run.
#
# At exit, the C++ exit handlers destroy the library's static std::shared_ptr<PyState>
# first and only then run its destructor function, which assigns to that destroyed
# shared_ptr and decrements the count in the freed block: a write into freed heap memory,
# and now and then glibc's "corrupted double-linked list" abort (exit 134) after a run that
# completed. finalize_fmus() (registered with atexit) frees the pooled instances and resets
# that pointer while it is valid, in every loaded pythonfmu library.

# The entry module name of the project's FMUs (orchestration/build.py: unique_module + "_slave")
_PROJECT_SLAVE_MODULE = re.compile(r"uavcosim_[a-z0-9_]+_[0-9a-f]{10}_slave")
POOL_LIMIT = 32
"""Reset pythonfmu instances kept for reuse, all FMUs together (least recently used go)."""


class _Instance:
    """A live fmi2Component with what its C side points to (fmpy slave, callbacks, token)."""

    __slots__ = ("slave", "callbacks", "token")

    def __init__(self, slave: Any, callbacks: Any, token: int):
        self.slave, self.callbacks, self.token = slave, callbacks, token


_POOL: OrderedDict[tuple, list[_Instance]] = OrderedDict()
_POOL_LOCK = threading.Lock()
_FAILED: list[_Instance] = []


def _pool_take(key: tuple) -> _Instance | None:
    with _POOL_LOCK:
        idle = _POOL.get(key)
        if not idle:
            return None
        inst = idle.pop()
        if not idle:
            del _POOL[key]
        return inst


def _pool_put(key: tuple, inst: _Instance) -> None:
    with _POOL_LOCK:
        _POOL.setdefault(key, []).append(inst)
        _POOL.move_to_end(key)
        evicted = []
        while sum(len(v) for v in _POOL.values()) > POOL_LIMIT:
            old_key, old = next(iter(_POOL.items()))
            evicted.append(old.pop(0))
            if not old:
                del _POOL[old_key]
    for e in evicted:
        _free_instance(e)


def _free_instance(inst: _Instance) -> None:
    """fmi2FreeInstance, then close the instance's handle on its library."""
    for release in (
        lambda: inst.slave.fmi2FreeInstance(inst.slave.component),
        inst.slave.freeLibrary,
    ):
        try:
            release()
        except Exception:  # noqa: BLE001 - teardown goes on whatever the instance says
            pass
    _ROUTES.pop(inst.token, None)


def pooled_instances() -> int:
    """How many reset pythonfmu instances wait for reuse in this process."""
    with _POOL_LOCK:
        return sum(len(v) for v in _POOL.values())


class _DlPhdrInfo(ctypes.Structure):
    """The leading fields of ``struct dl_phdr_info`` (``<link.h>``)."""

    _fields_ = [("dlpi_addr", ctypes.c_void_p), ("dlpi_name", ctypes.c_char_p)]


_DL_ITERATE_CB = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.POINTER(_DlPhdrInfo), ctypes.c_size_t, ctypes.c_void_p
)


def _loaded_libraries() -> list[str]:
    """The names every loaded shared object was loaded under (``dl_iterate_phdr``),
    deleted files included: ``dlopen(name, RTLD_NOLOAD)`` finds each of them."""
    names: list[str] = []

    def visit(info, _size, _data) -> int:
        name = info.contents.dlpi_name
        if name:
            names.append(os.fsdecode(name))
        return 0

    try:
        ctypes.CDLL(None).dl_iterate_phdr(_DL_ITERATE_CB(visit), None)
    except (AttributeError, OSError):  # pragma: no cover - a libc without it
        return []
    return names


def _reset_pythonfmu_states() -> int:
    """Call ``finalizePythonInterpreter`` once in every loaded pythonfmu library (those
    loaded outside this module too); the number of libraries reset."""
    import _ctypes

    mode = getattr(os, "RTLD_NOLOAD", 0) | getattr(os, "RTLD_LAZY", 1)
    done: set[int] = set()
    for path in _loaded_libraries():
        try:
            lib = ctypes.CDLL(path, mode=mode)  # only finds a loaded library, by name
        except OSError:
            continue
        try:
            fn = getattr(lib, "finalizePythonInterpreter", None)
            address = ctypes.cast(fn, ctypes.c_void_p).value if fn is not None else None
            if fn is not None and address not in done:
                done.add(address or 0)
                fn.restype = None
                fn()
        finally:
            _ctypes.dlclose(lib._handle)  # the reference RTLD_NOLOAD added
    return len(done)


def finalize_fmus() -> None:
    """Free every pooled pythonfmu instance (least recently used first), then reset each
    loaded pythonfmu library's interpreter state while it is valid (see the note above).

    Registered with :mod:`atexit`; safe to call at any time and more than once (a later
    instantiation starts over)."""
    with _POOL_LOCK:
        idle = [i for v in _POOL.values() for i in v]
        _POOL.clear()
    for inst in idle:
        _free_instance(inst)
    if sys.platform.startswith("linux"):
        _reset_pythonfmu_states()


def _after_fork_in_child() -> None:
    global _POOL_LOCK
    _POOL_LOCK = threading.Lock()


atexit.register(finalize_fmus)
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


class FmuUnit:
    """One FMU instance (FMI 2.0 Co-Simulation) driven through fmpy's ``FMU2Slave``.

    Log messages of the FMU (logging is always on, so Python tracebacks from pythonfmu
    slaves are kept) are collected per instance; a failed call raises
    :class:`FmuCallError` with the instance, the time and those messages.

    The project's own (pythonfmu) FMUs are instantiated once per FMU, instance name and
    process and then reused through ``fmi2Reset`` (see the note above ``_POOL``); a
    pythonfmu instance whose call failed is never called again.
    """

    def __init__(self, name: str, path: Path | str, unzip_dir: str | None = None):
        from fmpy import read_model_description

        self.name = name
        self.path = Path(path)
        if not self.path.exists():
            raise UavCosimError(f"instance {name!r}: FMU file not found: {self.path}")
        try:
            self.md = read_model_description(str(self.path), validate=False)
        except Exception as e:  # noqa: BLE001 - fmpy raises many types for a broken archive
            raise UavCosimError(f"instance {name!r}: cannot read {self.path}: {e}") from None
        if self.md.coSimulation is None:
            raise UavCosimError(f"instance {name!r}: {self.path} is not a Co-Simulation FMU")
        self._own_dir = unzip_dir is None
        self.unzip_dir = unzip_dir or extract_fmu(self.path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.depends = feedthrough(self.md)
        self.messages: deque[str] = deque(maxlen=200)
        self.slave: Any = None  # fmpy FMU2Slave once instantiated
        self._token = 0
        self.t = 0.0
        self._instantiated = False
        self._initialized = False
        self._pythonfmu, self._reuse_key = self._pythonfmu_identity()
        self._failed = False  # a pythonfmu call failed: never call this instance again
        out_vrs = [self.vars[n].valueReference for n in self.outputs]
        self._out_n = len(out_vrs)
        self._out_vr = (ctypes.c_uint * self._out_n)(*out_vrs)
        self._out_val = (ctypes.c_double * self._out_n)()

    def _pythonfmu_identity(self) -> tuple[bool, tuple | None]:
        """(a pythonfmu FMU?, the reuse key if it is one of the project's FMUs)."""
        try:
            entry = Path(self.unzip_dir, "resources", "slavemodule.txt").read_text().strip()
        except (OSError, UnicodeDecodeError):
            return False, None
        if not _PROJECT_SLAVE_MODULE.fullmatch(entry):
            return True, None
        return True, (entry, self.md.guid, self.md.coSimulation.modelIdentifier, self.name)

    # -- FMI calls ----------------------------------------------------------------------

    def _fail(self, function: str, status: int):
        if self._pythonfmu and self._instantiated:
            self._failed = True
        raise FmuCallError(self.name, function, self.t, status, list(self.messages)[-20:])

    def _bind(self) -> None:
        self._instantiated = True
        f = self.slave._functions
        self._set_real = f["fmi2SetReal"]
        self._get_real = f["fmi2GetReal"]
        self._do_step = f["fmi2DoStep"]
        self._c = self.slave.component

    def instantiate(self) -> None:
        if self._reuse_key is not None:
            reused = _pool_take(self._reuse_key)
            if reused is not None:  # reset when it was freed: as good as a new instance
                self.slave, self._callbacks, self._token = (
                    reused.slave,
                    reused.callbacks,
                    reused.token,
                )
                _ROUTES[self._token] = self.messages
                self._bind()
                return
        self._instantiate_new()

    def _instantiate_new(self) -> None:
        from fmpy import calloc, free
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=self.name,
        )
        cb = fmi2CallbackFunctions()
        cb.logger = _logger_callback(fmi2CallbackLoggerTYPE)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._token = next(_TOKENS)
        _ROUTES[self._token] = self.messages
        cb.componentEnvironment = ctypes.c_void_p(self._token)
        if not self._pythonfmu:
            # fmpy's proxy formats printf-style messages (vsnprintf). pythonfmu passes plain
            # text as the format: a "%s" in a slave's message (an exception echoing a
            # parameter value) would read stray arguments and crash the process.
            try:
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(cb))
            except ImportError:  # pragma: no cover - fmpy without the proxy: unformatted
                pass
        self._callbacks = cb  # keep alive while the instance lives
        try:
            self.slave.instantiate(callbacks=cb, loggingOn=True)
        except FMICallException:
            self._fail("fmi2Instantiate", 3)
        except Exception as e:  # noqa: BLE001 - loading a binary fails in many ways (OSError, ...)
            raise FmuCallError(
                self.name, "fmi2Instantiate", self.t, 3, list(self.messages) + [str(e)]
            ) from None
        self._bind()

    def _call(self, function: str, *args) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            getattr(self.slave, function)(*args)
        except FMICallException as e:
            self._fail("fmi2" + function[0].upper() + function[1:], getattr(e, "status", 3))

    def set_parameters(self, values: dict[str, Any]) -> None:
        """Set parameter start values by name (before initialization)."""
        for name, value in values.items():
            v = self.vars.get(name)
            if v is None:
                raise UavCosimError(f"instance {self.name!r}: unknown parameter {name!r}")
            if v.causality not in ("parameter", "input"):
                raise UavCosimError(
                    f"instance {self.name!r}: {name!r} is a {v.causality}, not a parameter"
                )
            vr = [v.valueReference]
            try:
                if v.type == "Real":
                    value = float(value)
                    self._call("setReal", vr, [value])
                elif v.type in ("Integer", "Enumeration"):
                    if isinstance(value, bool) or float(value) != int(float(value)):
                        raise ValueError
                    self._call("setInteger", vr, [int(float(value))])
                elif v.type == "Boolean":
                    if not isinstance(value, bool):
                        raise ValueError
                    self._call("setBoolean", vr, [value])
                elif v.type == "String":
                    if not isinstance(value, str):
                        value = json.dumps(value)
                    self._call("setString", vr, [value])
            except (TypeError, ValueError):
                raise UavCosimError(
                    f"instance {self.name!r}: parameter {name!r} is {v.type}, got {value!r}"
                ) from None

    def initialize(self, t0: float, stop: float | None) -> None:
        self.t = t0
        self._call("setupExperiment", None, t0, stop)
        self._call("enterInitializationMode")
        self._call("exitInitializationMode")
        self._initialized = True

    def input_setter(self, indices: Sequence[int]) -> Setter:
        """A fast setter of the inputs at ``indices`` (preallocated ctypes arrays)."""
        n = len(indices)
        vr = (ctypes.c_uint * n)(*[self.vars[self.inputs[i]].valueReference for i in indices])
        val: Any = (ctypes.c_double * n)()  # ctypes arrays take a list slice assignment
        set_real, c = self._set_real, self._c

        def setter(values: list[float]) -> None:
            val[:] = values
            status = set_real(c, vr, n, val)
            if status > 1:
                self._fail("fmi2SetReal", status)

        return setter

    def get_outputs(self) -> list[float]:
        status = self._get_real(self._c, self._out_vr, self._out_n, self._out_val)
        if status > 1:
            self._fail("fmi2GetReal", status)
        return self._out_val[:]

    def do_step(self, t: float, h: float) -> None:
        self.t = t
        status = self._do_step(self._c, t, h, 1)
        if status > 1:
            self._fail("fmi2DoStep", status)
        self.t = t + h

    def terminate(self) -> None:
        if self._initialized:
            self._initialized = False
            if self._failed:
                return
            try:
                self.slave.terminate()
            except Exception:  # noqa: BLE001 - a fatal FMU may refuse; freeing still proceeds
                self._failed = self._pythonfmu

    def free(self) -> None:
        """``fmi2FreeInstance``; for the project's FMUs ``fmi2Reset`` and back to the pool.

        A pythonfmu instance whose call failed is kept and never called again, the
        project's own included: its slave may have raised outside the methods that give
        pythonfmu back the references it releases (``components/common/fmi_slave.py``, for
        hosts that free it), and a second release would crash the interpreter."""
        if not self._instantiated:
            return
        self._instantiated = False
        if self._failed:
            _FAILED.append(_Instance(self.slave, self._callbacks, self._token))
            _ROUTES.pop(self._token, None)
            self.slave, self._token = None, 0  # its library stays loaded
            return
        if self._reuse_key is not None:
            try:
                self.slave.reset()
            except Exception:  # noqa: BLE001 - fmpy raises FMICallException, or worse
                _FAILED.append(_Instance(self.slave, self._callbacks, self._token))
            else:
                _pool_put(self._reuse_key, _Instance(self.slave, self._callbacks, self._token))
            _ROUTES.pop(self._token, None)
            self.slave, self._token = None, 0
            return
        try:
            self.slave.fmi2FreeInstance(self.slave.component)
        except Exception:  # noqa: BLE001 - a fatal FMU may refuse; unloading still proceeds
            pass

    def unload(self) -> None:
        """Close this unit's handle on the shared library and remove this unit's own
        extraction folder. Every instance loaded the library once (``dlopen`` counts), so
        instances of one FMU can be freed and unloaded in any order. A pooled or failed
        pythonfmu instance keeps its library loaded.
        """
        if self.slave is not None:
            try:
                self.slave.freeLibrary()
            except Exception:  # noqa: BLE001 - teardown goes on whatever the library says
                pass
            self.slave = None
        _ROUTES.pop(self._token, None)
        if self._own_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def describe(self) -> dict[str, dict[str, Any]]:
        """Name -> {causality, type, variability, unit} of every variable."""
        return describe_variables(self.md)


class ComponentUnit:
    """A pure component run in-process, with the same interface as :class:`FmuUnit`."""

    def __init__(
        self, name: str, component_cls: type[Component], parameters: dict[str, Any] | None = None
    ):
        from components.common.component import params_from_flat

        self.name = name
        self.cls = component_cls
        self.inputs = list(component_cls.INPUTS)
        self.outputs = list(component_cls.OUTPUTS)
        self.depends = {o: set(component_cls.DEPENDS.get(o, ())) for o in self.outputs}
        self._params_from_flat = params_from_flat
        self._param_values: dict[str, Any] = dict(parameters or {})
        self.comp: Any = None  # the Component, once initialized
        self.t = 0.0
        self.messages: deque[str] = deque(maxlen=50)

    def instantiate(self) -> None:
        self._u = list(self.cls.default_inputs(self.cls.Params()))

    def set_parameters(self, values: dict[str, Any]) -> None:
        self._param_values.update(values)

    def initialize(self, t0: float, stop: float | None) -> None:
        self.t = t0
        try:
            params = self._params_from_flat(self.cls.Params, self._param_values)
            self.comp = self.cls(params, t0)
        except (KeyError, ValueError) as e:
            raise UavCosimError(f"instance {self.name!r}: {e}") from None
        self._u = list(self.cls.default_inputs(params))
        self._dirty = True

    def input_setter(self, indices: Sequence[int]) -> Setter:
        u = self._u
        idx = list(indices)

        def setter(values: list[float]) -> None:
            for i, v in zip(idx, values):
                u[i] = v
            self._dirty = True

        return setter

    def get_outputs(self) -> list[float]:
        if self._dirty:
            try:
                self._y = self.comp.evaluate(self.t, self._u)
            except Exception as e:  # noqa: BLE001 - any error of a law is the unit's failure
                raise FmuCallError(
                    self.name, "evaluate", self.t, 4, [f"{type(e).__name__}: {e}"]
                ) from None
            self._dirty = False
        return list(self._y)

    def do_step(self, t: float, h: float) -> None:
        self.t = t
        try:
            self.comp.advance(t, h, self._u)
        except Exception as e:  # noqa: BLE001 - any error of a law is the unit's failure
            raise FmuCallError(self.name, "advance", t, 4, [f"{type(e).__name__}: {e}"]) from None
        self.t = t + h
        self._dirty = True

    def terminate(self) -> None:
        pass

    def free(self) -> None:
        self.comp = None

    def unload(self) -> None:
        pass

    def describe(self) -> dict[str, dict[str, Any]]:
        from components.common.component import flat_parameters

        units = self.cls.UNITS
        d = {
            n: variable_attributes("input", "Real", "continuous", units.get(n)) for n in self.inputs
        }
        d.update(
            {
                n: variable_attributes("output", "Real", "continuous", units.get(n))
                for n in self.outputs
            }
        )
        kinds = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}
        for name, _f, _i, default, unit, _d in flat_parameters(self.cls.Params):
            d[name] = variable_attributes(
                "parameter", kinds.get(type(default), "Real"), "fixed", unit or None
            )
        return d


class Units(Mapping[str, Unit]):
    """The units of one run, by instance name, and the FMU folders they were unpacked to.

    :meth:`close` removes those folders; call it after every unit is unloaded.
    """

    def __init__(self, units: dict[str, Unit], extracted: dict[Path, str]):
        self._units = units
        self._extracted = extracted

    def __getitem__(self, name: str) -> Unit:
        return self._units[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._units)

    def __len__(self) -> int:
        return len(self._units)

    def temp_dirs(self) -> list[str]:
        """The temporary folders the units unpacked their FMUs into."""
        own = [
            str(u.unzip_dir)
            for u in self._units.values()
            if isinstance(u, FmuUnit) and u._own_dir and u.unzip_dir
        ]
        return list(self._extracted.values()) + own

    def close(self) -> None:
        for d in self._extracted.values():
            shutil.rmtree(d, ignore_errors=True)
        self._extracted.clear()


def extract_fmu(path: Path | str) -> str:
    """Unpack an FMU into a new temporary folder (fmpy's ``extract``); the folder is
    removed if unpacking fails part-way (fmpy's own would be left behind)."""
    from fmpy import extract

    folder = tempfile.mkdtemp()
    try:
        return str(extract(str(path), unzipdir=folder))
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise


def make_units(system: System) -> Units:
    """One unit per instance of ``system``; each FMU file is unpacked once."""
    units: dict[str, Unit] = {}
    extracted: dict[Path, str] = {}
    made = Units(units, extracted)
    try:
        for name, inst in system.instances.items():
            if inst.component is not None:
                units[name] = ComponentUnit(name, inst.component, inst.parameters)
                continue
            path = Path(inst.fmu) if inst.fmu is not None else None
            if path is None or not path.exists():
                raise UavCosimError(
                    f"{system.source}: instances.{name}.fmu: FMU file not found: {path}"
                )
            key = path.resolve()
            if key not in extracted:
                try:
                    extracted[key] = extract_fmu(path)
                except Exception as e:  # noqa: BLE001 - fmpy raises many types for a bad zip
                    raise UavCosimError(
                        f"{system.source}: instances.{name}.fmu: cannot unpack {path}: {e}"
                    ) from None
            units[name] = FmuUnit(name, path, unzip_dir=extracted[key])
    except BaseException:  # noqa: BLE001 - whatever stops the setup, remove what was unpacked
        made.close()
        raise
    return made
