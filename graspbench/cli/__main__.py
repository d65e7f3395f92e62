"""``python -m graspbench.cli``: the ``graspbench`` command."""

import sys

from graspbench.cli import main

sys.exit(main())
