"""`python -m fmurig`: the same as the `fmurig` command."""
import sys

from fmurig.cli import main

sys.exit(main())
