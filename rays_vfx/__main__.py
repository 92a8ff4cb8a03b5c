"""``python -m rays_vfx``: the ``rays-vfx`` command."""

import sys

from rays_vfx.cli import main

sys.exit(main())
