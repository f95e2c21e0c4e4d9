"""``python -m dvao.train ...`` = ``dvao train ...`` (handy under ``torchrun -m dvao.train``)."""

import sys

from dvao.cli.main import main

sys.exit(main(["train", *sys.argv[1:]]))
