import sys

from evojax_rl.cli import main

sys.exit(main())
