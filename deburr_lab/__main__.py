import sys

from deburr_lab.cli import main

sys.exit(main())
