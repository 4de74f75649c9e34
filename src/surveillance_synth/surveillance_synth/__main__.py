"""``python -m surveillance_synth``: the synthesis command line (CONTRACT §5)."""

import sys

from surveillance_synth.cli import main

sys.exit(main())
