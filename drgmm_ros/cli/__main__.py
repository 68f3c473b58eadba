"""``python -m drgmm_ros.cli``: the ``drgmm`` command (:func:`drgmm_ros.cli.main`)."""

import sys

from . import main

sys.exit(main())
