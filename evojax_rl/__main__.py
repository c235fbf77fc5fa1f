"""`python -m evojax_rl`: the `evojax-rl` command line."""
import sys

from evojax_rl.cli import main

sys.exit(main())
