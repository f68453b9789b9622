"""The compiled core: the copy for the best instruction set this CPU runs (isa.py), which takes this
module's place, so that `bvhlab._core` is that compiled module."""

import sys

from .isa import load

sys.modules[__name__] = load()
