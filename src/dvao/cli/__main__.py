"""``python -m dvao.cli COMMAND ...`` = ``dvao COMMAND ...`` (handy under ``torchrun -m dvao.cli train``)."""

import sys

from dvao.cli.main import main

sys.exit(main())
