"""`python -m azacc.cli`: the same as the `azacc` command."""

import sys

from . import main

sys.exit(main())
