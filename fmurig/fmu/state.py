"""An FMU's complete state as plain data, for fmi2GetFMUstate and its serialization.

The state of a slave is every attribute its model keeps (parameters, inputs, time,
integrator states, filter memories, delay lines, random generators, caches, the error
state), walked as an object graph and written as JSON of tagged values:

    null, true, 1, 2.5, "text"         themselves (floats round-trip exactly: repr)
    ["L", id, [...]]  ["T", [...]]      list (shared by identity), tuple
    ["D", id, [[k, v], ...]]            dict
    ["S", [...]]  ["Q", id, maxlen, [...]]   set or frozenset, collections.deque
    ["R", id, [version, [ints], gauss]]      random.Random, by getstate()
    ["O", id, "module:Class", [[name, v], ...]]   an instance of the FMU's own classes
    ["N", "module:Class", [...]]        a named tuple of the FMU's own classes
    ["M", object, "name"]               a method of such an instance, bound to it
    ["P", "module:function"]            a plain function of the FMU's own modules
    ["F", "nan" | "inf" | "-inf"]       non-finite floats
    ["@", id]                           an object met before (aliasing is kept)

A class may name fields derived from the others in `transient_state`: they are left out,
and its `restore_transient()` makes them again once the whole state is read (compiled
expressions, caches).

Reading never executes code from the bytes: classes are found by name only among the
FMU's own modules already imported (no import, no pickle), instances are made with
`object.__new__` and filled field by field, and anything else is refused with
`StateError`.
"""
import inspect
import json
import math
import random
import sys
import types
from collections import deque

FORMAT = 1


class StateError(ValueError):
    """A state that cannot be taken or restored; the message names the culprit."""


def _in_packages(module, packages):
    return isinstance(module, str) and any(module == p or module.startswith(p + ".") for p in packages)


def _is_method(cls, name):
    return isinstance(inspect.getattr_static(cls, name, None), types.FunctionType)


def _class_name(cls):
    return f"{cls.__module__}:{cls.__qualname__}"


class _Writer:
    def __init__(self, packages):
        self.packages = packages
        self.ids = {}

    def owns(self, thing):
        return _in_packages(getattr(thing, "__module__", None), self.packages)

    def seen(self, value):
        key = id(value)
        if key in self.ids:
            return ["@", self.ids[key][0]], None
        self.ids[key] = (len(self.ids), value)   # the value is kept alive: ids stay unique
        return None, self.ids[key][0]

    def write(self, value, where):
        if value is None or isinstance(value, (bool, str)):
            return value
        kind = type(value)
        if kind is int:
            return value
        if kind is float:
            return value if math.isfinite(value) else ["F", repr(value)]
        if kind is tuple:
            return ["T", [self.write(v, f"{where}[{i}]") for i, v in enumerate(value)]]
        if kind in (set, frozenset):
            return ["S", [self.write(v, f"{where}{{}}") for v in sorted(value, key=repr)],
                    kind is frozenset]
        if self.owns(kind) and isinstance(value, tuple):
            return ["N", _class_name(kind), [self.write(v, f"{where}[{i}]") for i, v in enumerate(value)]]
        reference, ident = self.seen(value)
        if reference:
            return reference
        if kind is list:
            return ["L", ident, [self.write(v, f"{where}[{i}]") for i, v in enumerate(value)]]
        if kind is dict:
            return ["D", ident, [[self.write(k, f"{where} key"), self.write(v, f"{where}[{k!r}]")]
                                 for k, v in value.items()]]
        if kind is deque:
            return ["Q", ident, value.maxlen, [self.write(v, f"{where}[{i}]") for i, v in enumerate(value)]]
        if kind is random.Random:
            version, internal, gauss = value.getstate()
            return ["R", ident, [version, list(internal), gauss]]
        if kind is types.MethodType and self.owns(type(value.__self__)) and _is_method(
                type(value.__self__), value.__name__):
            return ["M", self.write(value.__self__, f"{where}.__self__"), value.__name__]
        if kind is types.FunctionType and self.owns(value) and "<" not in value.__qualname__:
            return ["P", f"{value.__module__}:{value.__qualname__}"]
        if self.owns(kind) and hasattr(value, "__dict__") and not callable(value):
            transient = getattr(kind, "transient_state", ())
            return ["O", ident, _class_name(kind),
                    [[name, self.write(v, f"{where}.{name}")] for name, v in vars(value).items()
                     if name not in transient]]
        raise StateError(f"{where}: a {kind.__module__}.{kind.__qualname__} cannot be part of an FMU state")


class _Reader:
    def __init__(self, packages):
        self.packages = packages
        self.objects = {}
        self.rebuilt = []   # objects whose transient fields are made again once all is read

    def find(self, name, what=type):
        """The class (or function) `name` of the FMU's own modules, already imported."""
        module_name, _, qualname = name.partition(":")
        found = sys.modules.get(module_name) if _in_packages(module_name, self.packages) else None
        parts = qualname.split(".")
        for depth, part in enumerate(parts):
            found = found.__dict__.get(part) if found is not None else None
            expected = what if depth == len(parts) - 1 else type
            if not isinstance(found, expected) or found.__module__ != module_name:
                raise StateError(f"{name} is not one of this FMU's {'classes' if what is type else 'functions'}")
        return found

    def find_class(self, name):
        return self.find(name)

    def keep(self, ident, value):
        if not isinstance(ident, int) or ident in self.objects:
            raise StateError("an object identity is malformed or repeated")
        self.objects[ident] = value
        return value

    def read(self, item):
        if item is None or isinstance(item, (bool, str, int, float)):
            return item
        if not isinstance(item, list) or not item or not isinstance(item[0], str):
            raise StateError(f"unexpected value {item!r:.60}")
        tag, rest = item[0], item[1:]
        try:
            return self._read_tagged(tag, rest)
        except (TypeError, ValueError, IndexError, KeyError, AttributeError) as exc:
            if isinstance(exc, StateError):
                raise
            raise StateError(f"a malformed '{tag}' entry ({exc})") from None

    def _read_tagged(self, tag, rest):
        if tag == "F":
            if rest[0] not in ("nan", "inf", "-inf"):
                raise StateError(f"'{rest[0]}' is not a non-finite float")
            return float(rest[0])
        if tag == "T":
            return tuple(self.read(v) for v in rest[0])
        if tag == "S":
            values = [self.read(v) for v in rest[0]]
            return frozenset(values) if rest[1] else set(values)
        if tag == "@":
            if rest[0] not in self.objects:
                raise StateError(f"reference to unknown object {rest[0]!r}")
            return self.objects[rest[0]]
        if tag == "L":
            target = self.keep(rest[0], [])
            target.extend(self.read(v) for v in rest[1])
            return target
        if tag == "D":
            target = self.keep(rest[0], {})
            for key, value in rest[1]:
                target[self.read(key)] = self.read(value)
            return target
        if tag == "Q":
            maxlen = rest[1]
            if maxlen is not None and (type(maxlen) is not int or maxlen < 0):
                raise StateError(f"deque length {maxlen!r} is malformed")
            target = self.keep(rest[0], deque(maxlen=maxlen))
            target.extend(self.read(v) for v in rest[2])
            return target
        if tag == "R":
            version, internal, gauss = rest[1]
            if (type(version) is not int or len(internal) != 625
                    or not all(type(x) is int and 0 <= x < 2 ** 32 for x in internal[:624])
                    or type(internal[624]) is not int or not 0 <= internal[624] <= 624
                    or not (gauss is None or type(gauss) is float)):
                raise StateError("a random generator's state is malformed")
            generator = self.keep(rest[0], random.Random())
            generator.setstate((version, tuple(internal), gauss))
            return generator
        if tag == "N":
            cls = self.find_class(rest[0])
            if not issubclass(cls, tuple):
                raise StateError(f"class {rest[0]} is not a named tuple")
            return tuple.__new__(cls, [self.read(v) for v in rest[1]])
        if tag == "O":
            cls = self.find_class(rest[1])
            if issubclass(cls, tuple) or not hasattr(cls, "__dict__"):
                raise StateError(f"class {rest[1]} cannot be restored field by field")
            target = self.keep(rest[0], object.__new__(cls))
            for name, value in rest[2]:
                if not isinstance(name, str):
                    raise StateError(f"field name {name!r} of {rest[1]} is malformed")
                target.__dict__[name] = self.read(value)
            if getattr(cls, "transient_state", ()):
                self.rebuilt.append(target)
            return target
        if tag == "M":
            target, name = self.read(rest[0]), rest[1]
            if not (isinstance(name, str) and _in_packages(type(target).__module__, self.packages)
                    and _is_method(type(target), name)):
                raise StateError(f"'{name}' is not a method of this FMU's classes")
            return types.MethodType(inspect.getattr_static(type(target), name), target)
        if tag == "P":
            return self.find(rest[0], types.FunctionType)
        raise StateError(f"unknown tag '{tag}'")


def capture(fields, packages):
    """Bytes of `fields` ({attribute: value}); instances of classes of `packages` (dotted
    package names, with their subpackages) are included field by field."""
    writer = _Writer(packages)
    tree = [[name, writer.write(value, name)] for name, value in fields.items()]
    return json.dumps([FORMAT, tree], separators=(",", ":"), allow_nan=False).encode()


def restore(data, packages):
    """{attribute: value} from bytes made by `capture`; StateError if they are not such bytes."""
    try:
        document = json.loads(bytes(data).decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise StateError(f"the state is not readable ({exc.__class__.__name__})") from None
    if not (isinstance(document, list) and len(document) == 2 and document[0] == FORMAT
            and isinstance(document[1], list)):
        raise StateError("the state is not in this FMU's format")
    reader = _Reader(packages)
    fields = {}
    try:
        for entry in document[1]:
            name, value = entry
            if not isinstance(name, str):
                raise StateError(f"attribute name {name!r} is malformed")
            fields[name] = reader.read(value)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, StateError):
            raise
        raise StateError(f"the state is malformed ({exc})") from None
    except RecursionError:
        raise StateError("the state is nested too deeply") from None
    try:
        for target in reader.rebuilt:
            target.restore_transient()
    except (AttributeError, TypeError, ValueError, KeyError, IndexError, ArithmeticError) as exc:
        raise StateError(f"the state is malformed ({exc.__class__.__name__}: {exc})") from None
    return fields
