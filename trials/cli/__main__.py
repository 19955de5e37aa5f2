"""``python -m assistlab.trials.cli``: the ``assistlab`` command."""

import sys

from assistlab.trials.cli.main import main

sys.exit(main())
