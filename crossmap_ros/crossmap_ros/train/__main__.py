"""`python -m crossmap_ros.train ...`: the entry point torchrun starts in every process."""

import sys

from crossmap_ros.commands.train import main

sys.exit(main())
