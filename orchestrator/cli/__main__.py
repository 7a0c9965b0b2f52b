"""``python -m orchestrator.cli COMMAND [options]``: the console scripts' start path without the scripts.

COMMAND is ``cosim``, ``build``, ``paper`` or ``sweep`` (``iqv-cosim`` ... ``iqv-sweep``).  Nothing but
:mod:`orchestrator.cli` is imported before signals are deferred.
"""

import sys

from . import COMMANDS, launch

if len(sys.argv) < 2 or sys.argv[1] not in COMMANDS:
    names = ", ".join(COMMANDS)
    print(f"usage: python -m orchestrator.cli {{{names}}} [options]; one of {names} is required", file=sys.stderr)
    sys.exit(2)
name = sys.argv.pop(1)
sys.argv[0] = COMMANDS[name].prog
launch(name)
