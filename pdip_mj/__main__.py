import sys

from pdip_mj.cli import main

sys.exit(main())
