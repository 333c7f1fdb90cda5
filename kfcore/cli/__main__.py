import sys

from kfcore.cli import main

sys.exit(main())
