"""What `stepping.h` declares, read from the header itself: the master core's algorithms,
its failure kinds, the order of a component's lifecycle functions, the `Failure` record
and every function's prototype. The header is the one declaration; the planner, the CLI
and the ctypes binding (`stepping.py`) derive from it."""
import re
from functools import lru_cache
from pathlib import Path

HEADER = Path(__file__).with_name("stepping.h")
HEADERS = (HEADER, HEADER.with_name("snapshot_bytes.h"))   # every header stepping.c includes


@lru_cache(maxsize=1)
def _text():
    text = HEADER.read_text()
    return re.sub(r"/\*.*?\*/", " ", text, flags=re.S)


def algorithms():
    """{name: help} of the master's algorithms, the default first."""
    found = re.findall(r'X\((\w+), "([^"]+)", "([^"]+)"\)', HEADER.read_text())
    return {name: help for _, name, help in found}


def constants(prefix):
    """{NAME: value} of the enumerators starting with `prefix` (implicit values counted)."""
    found = {}
    for body in re.findall(r"enum\s*\{(.*?)\}", _text(), flags=re.S):
        value = -1
        for item in (part.strip() for part in body.split(",")):
            name, _, given = item.partition("=")
            name = name.strip()
            if not re.fullmatch(r"\w+", name):
                continue
            value = int(given) if given.strip() else value + 1
            if name.startswith(prefix):
                found[name] = value
    return found


def type_codes():
    """{FMI type: the code the core moves it as} (Enumerations travel as Integers)."""
    codes = constants("")
    return {"Real": codes["REAL"], "Integer": codes["INTEGER"], "Enumeration": codes["INTEGER"],
            "Boolean": codes["BOOLEAN"], "String": codes["STRING"]}


def failure_fields():
    """[(C type, field name)] of `Failure`, in order."""
    body = re.search(r"typedef struct \{(.*?)\} Failure;", _text(), flags=re.S).group(1)
    fields = []
    for declaration in filter(None, (part.strip() for part in body.split(";"))):
        ctype, names = declaration.split(None, 1)
        fields += [(ctype, name.strip()) for name in names.split(",")]
    return fields


def prototypes():
    """{function: (return type, [parameter types])} of the `loop_` functions, the types
    as C text without names (`const int *`)."""
    found = {}
    for returns, name, parameters in re.findall(r"([\w\s\*]+?)\s*\b(loop_\w+)\(([^)]*)\);", _text()):
        types = []
        for parameter in (p.strip() for p in parameters.split(",")):
            types.append(re.sub(r"\s*\w+$", "", parameter).strip())
        found[name] = (" ".join(returns.split()), types)
    return found
