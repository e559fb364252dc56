"""``python -m pdip_mj``: the ``pdip-mj`` command line (`pdip_mj.cli`)."""

import sys

from pdip_mj.cli import main

__all__: list[str] = []

if __name__ == "__main__":
    sys.exit(main())
