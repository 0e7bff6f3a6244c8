"""`python -m chaincatch` is the `chaincatch` command."""

import sys

from chaincatch.cli import main

sys.exit(main())
