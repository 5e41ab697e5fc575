"""`python -m pbdpomdp` runs the command line."""
import sys

from pbdpomdp.cli import main

sys.exit(main())
