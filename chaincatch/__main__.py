"""`python -m chaincatch` is the `chaincatch` command."""

import sys

try:
    from chaincatch.cli import main
except KeyboardInterrupt:  # Ctrl-C while it starts: a stop, as cli.main says it
    sys.exit(130)  # errors.EXIT_INTERRUPTED, spelt out: importing it may be what was cut

sys.exit(main())
