"""A thin pythonfmu adapter around a pure :class:`~.component.Component`.

The slave registers the component's parameters (FMI ``parameter``, variability
``fixed``), inputs and outputs (``continuous``), builds the component when initialization
ends, computes outputs lazily from the current inputs (direct feedthrough, as declared in
``DEPENDS``) and delegates ``do_step`` to ``Component.advance``.

``to_xml`` completes what pythonfmu 0.7 writes: units and ``UnitDefinitions``,
descriptions, the output ``dependencies`` (empty for outputs without direct feedthrough,
which lets a master order the FMUs) and ``ModelStructure/InitialUnknowns``.

pythonfmu 0.7.0's binary (``PySlaveInstance.cpp``) mishandles Python references; the
slave repairs what it can see from Python, exactly, so that nothing needs pinning:

- every ``fmi2Instantiate`` inserts the FMU's resources folder at ``sys.path[0]`` (one
  more entry per instance ever made) and releases one reference to the entry module's
  namespace that it does not own. :meth:`ComponentSlave.__init__` runs right after, so it
  removes that entry and gives the namespace its reference back (:func:`_repair_instantiate`);
- a Python exception escaping a call of the binary (``handle_py_exception``) releases its
  references to the slave, its class and its log queue, and ``fmi2FreeInstance`` releases
  them again. Every method the binary calls is wrapped (:func:`_binary_entry`): on an
  exception it adds those three references first, so the count stays exact whether the
  host then frees the instance or not.

Not repairable from here (small, per ``fmi2Instantiate``): the class lookup leaks about
1 KB (the MRO list, its repr strings and bytes) and each log message three attribute
references. The project's master reuses instances through ``fmi2Reset`` instead of
re-instantiating (``orchestration/engine/units.py``), and resets pythonfmu's interpreter
state before the process exits (its static destructors run in the wrong order at exit).
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys
from typing import ClassVar
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String

from .component import Component, flat_parameters, params_from_flat

PROJECT_VERSION = "0.1.0"

_XSD_SPECIAL = {"nan": "NaN", "inf": "INF", "-inf": "-INF"}

# Py_IncRef through a private prototype (setting argtypes on ctypes.pythonapi's shared
# function object would change it for every other user in the process).
_py_incref = ctypes.PYFUNCTYPE(None, ctypes.py_object)(("Py_IncRef", ctypes.pythonapi))

# The Fmi2Slave methods pythonfmu 0.7's binary calls on a live instance
# (PyObject_CallMethod(pInstance_, ...) in PySlaveInstance.cpp).
BINARY_CALLS = (
    "setup_experiment",
    "enter_initialization_mode",
    "exit_initialization_mode",
    "do_step",
    "terminate",
    "set_real",
    "set_integer",
    "set_boolean",
    "set_string",
    "get_real",
    "get_integer",
    "get_boolean",
    "get_string",
    "_get_fmu_state",
    "_set_fmu_state",
)


def _repair_instantiate(slave: Fmi2Slave) -> bool:
    """Undo what pythonfmu 0.7's ``fmi2Instantiate`` did to the interpreter just before it
    created ``slave``: its resources folder at ``sys.path[0]`` and the released reference
    to the entry module's namespace. True if ``slave`` was created by the binary (a
    resources folder with ``slavemodule.txt`` that is ``sys.path[0]``); ``fmi2Reset`` and
    the builder create slaves without either, and nothing is changed then."""
    resources = getattr(slave, "resources", None)
    if not resources or not sys.path or sys.path[0] != resources:
        return False
    try:
        with open(os.path.join(resources, "slavemodule.txt"), encoding="utf-8") as f:
            entry = f.readline().strip()
    except OSError:
        return False
    entry_module = sys.modules.get(entry)
    if entry_module is None:
        return False
    del sys.path[0]  # the package is imported; its own modules resolve through __path__
    _py_incref(vars(entry_module))  # the one reference findClass() released
    return True


def _binary_entry(method):
    """Wrap a method the binary calls: an exception leaving it gives the slave, its class
    and its log queue the references ``handle_py_exception`` is about to release."""

    @functools.wraps(method)
    def call(self, *args, **kwargs):
        depth = self.__dict__.get("_binary_depth", 0)
        self.__dict__["_binary_depth"] = depth + 1
        try:
            return method(self, *args, **kwargs)
        except BaseException:
            if depth == 0:  # the outermost call is the one the binary made
                for obj in (self, type(self), self.log_queue):
                    _py_incref(obj)
            raise
        finally:
            self.__dict__["_binary_depth"] = depth

    call.__uavcosim_binary_entry__ = True
    return call


def _wrap_binary_calls(cls: type, names: tuple[str, ...]) -> None:
    for name in names:
        method = cls.__dict__.get(name)
        if method is not None and not getattr(method, "__uavcosim_binary_entry__", False):
            setattr(cls, name, _binary_entry(method))


class ComponentSlave(Fmi2Slave):
    """Base class of every FMU slave of the project (set ``component_cls``)."""

    component_cls: ClassVar[type[Component]]
    description = "uavcosim component"
    author = "uavcosim developers"
    version = PROJECT_VERSION
    license = "MIT"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        _wrap_binary_calls(cls, BINARY_CALLS)  # overrides in subclasses are entries too

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _repair_instantiate(self)
        cls = self.component_cls
        self.modelName = type(self).__name__
        self._units: dict[str, str] = {}
        self._descr: dict[str, str] = {}
        self._param_values: dict[str, object] = {}
        self._comp: Component | None = None
        self._t = 0.0
        self._dirty = True
        self._y: list[float] = []
        for fmu_name, _field, _idx, default, unit, desc in flat_parameters(cls.Params):
            self._register_parameter(fmu_name, default, unit, desc)
        self._u = [float(v) for v in cls.default_inputs(cls.Params())]
        for i, name in enumerate(cls.INPUTS):
            self._units[name] = cls.UNITS.get(name, "")
            self._descr[name] = cls.DESCRIPTIONS.get(name, "")
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous,
                    getter=lambda i=i: self._u[i],
                    setter=lambda v, i=i: self._set_input(i, v),
                ),
                nested=False,
            )
        for j, name in enumerate(cls.OUTPUTS):
            self._units[name] = cls.UNITS.get(name, "")
            self._descr[name] = cls.DESCRIPTIONS.get(name, "")
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous,
                    getter=lambda j=j: self._output(j),
                ),
                nested=False,
            )
        # value reference -> index of each input and output (the fast get_real/set_real)
        self._in_index = {self._vr(name): i for i, name in enumerate(cls.INPUTS)}
        self._out_index = {self._vr(name): j for j, name in enumerate(cls.OUTPUTS)}

    def _vr(self, name: str) -> int:
        return next(vr for vr, v in self.vars.items() if v.name == name)

    # -- registration -------------------------------------------------------------------
    def _register_parameter(self, name, default, unit, desc):
        self._param_values[name] = default
        self._units[name] = unit
        self._descr[name] = desc
        kw = dict(
            causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.fixed,
            getter=lambda n=name: self._param_values[n],
            setter=lambda v, n=name: self._set_parameter(n, v),
        )
        if isinstance(default, bool):
            var = Boolean(name, **kw)
        elif isinstance(default, int):
            var = Integer(name, **kw)
        elif isinstance(default, float):
            var = Real(name, **kw)
        elif isinstance(default, str):
            var = String(name, **kw)
        else:
            raise TypeError(f"parameter {name!r}: unsupported type {type(default).__name__}")
        self.register_variable(var, nested=False)

    def _set_parameter(self, name, value):
        if self._comp is not None:
            self.log(f"parameter {name!r} set after initialization is ignored")
            return
        self._param_values[name] = value

    def _set_input(self, i: int, value: float) -> None:
        self._u[i] = value
        self._dirty = True

    # -- lifecycle ----------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t = float(start_time)

    def _build(self) -> Component:
        cls = self.component_cls
        params = params_from_flat(cls.Params, self._param_values)
        self._comp = cls(params, self._t)
        self._dirty = True
        return self._comp

    def exit_initialization_mode(self):
        self._build()

    def _output(self, j: int) -> float:
        if self._dirty:
            comp = self._comp if self._comp is not None else self._build()
            self._y = comp.evaluate(self._t, self._u)
            self._dirty = False
        return self._y[j]

    # -- the master's calls: values by reference, without pythonfmu's per-variable loop ---
    def get_real(self, vrs):
        """Outputs by value reference, as ``Fmi2Slave.get_real`` (the same floats); any
        other reference (an input, a parameter, a wrong type) takes pythonfmu's path."""
        index = self._out_index
        try:
            at = [index[vr] for vr in vrs]
        except KeyError:
            return Fmi2Slave.get_real(self, vrs)
        if self._dirty:
            comp = self._comp if self._comp is not None else self._build()
            self._y = comp.evaluate(self._t, self._u)
            self._dirty = False
        y = self._y
        return [float(y[j]) for j in at]

    def set_real(self, vrs, values):
        """Inputs by value reference, as ``Fmi2Slave.set_real``; any other reference takes
        pythonfmu's path."""
        index = self._in_index
        if not all(vr in index for vr in vrs):
            return Fmi2Slave.set_real(self, vrs, values)
        u = self._u
        for vr, v in zip(vrs, values):
            u[index[vr]] = v
        self._dirty = True
        return None

    def do_step(self, current_time: float, step_size: float) -> bool:
        comp = self._comp if self._comp is not None else self._build()
        comp.advance(current_time, step_size, self._u)
        self._t = current_time + step_size
        self._dirty = True
        return True

    # -- model description --------------------------------------------------------------
    def to_xml(self, model_options=None) -> Element:
        root = super().to_xml(model_options or {})
        cls = self.component_cls
        index = {}
        for pos, sv in enumerate(root.find("ModelVariables"), start=1):
            name = sv.get("name")
            index[name] = pos
            if self._descr.get(name):
                sv.set("description", self._descr[name])
            real = sv.find("Real")
            if real is not None and self._units.get(name):
                real.set("unit", self._units[name])
            if real is not None and real.get("start") in _XSD_SPECIAL:
                real.set("start", _XSD_SPECIAL[real.get("start")])  # xs:double spelling
        units = sorted({u for n, u in self._units.items() if u and n in index})
        if units:
            ud = Element("UnitDefinitions")
            for u in units:
                SubElement(ud, "Unit", name=u)
            children = list(root)
            pos = [c.tag for c in children].index("CoSimulation") + 1
            root.insert(pos, ud)
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        if cls.OUTPUTS:
            outs = SubElement(structure, "Outputs")
            init = SubElement(structure, "InitialUnknowns")
            for name in cls.OUTPUTS:
                deps = " ".join(str(index[i]) for i in cls.DEPENDS.get(name, ()))
                for node in (outs, init):
                    SubElement(node, "Unknown", index=str(index[name]), dependencies=deps)
        return root


# Fmi2Slave's own entries (set_real, get_real, ...) and ComponentSlave's overrides.
for _name in BINARY_CALLS:
    if _name not in ComponentSlave.__dict__:
        setattr(ComponentSlave, _name, getattr(Fmi2Slave, _name))
_wrap_binary_calls(ComponentSlave, BINARY_CALLS)
