"""``python -m pygen.cli``: the same entry point as the ``pygen`` script."""
import sys

from pygen.cli.main import main

sys.exit(main())
