"""Child processes of the checks: `fmpy PATH START STOP STEP`, `libcosim PATH STEP STEPS`."""
import json
import sys

from fmurig.toolchain.conformance.runs import _fmpy_run, _libcosim_run

if sys.argv[1:2] == ["fmpy"]:
    _fmpy_run(sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]))
elif sys.argv[1:2] == ["libcosim"]:
    print(json.dumps(_libcosim_run(sys.argv[2], float(sys.argv[3]), int(sys.argv[4]))))
else:
    sys.exit("usage: python -m fmurig.toolchain.conformance fmpy|libcosim ...")
