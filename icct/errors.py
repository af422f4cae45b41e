"""The toolkit's error hierarchy: every refusal of bad input derives from ``IcctError``.

A file, an argument or a request the toolkit cannot take raises a subclass named for the
layer that refused it (``icct.ir.IRError``, ``verify.PropertyError``, ``verify.PlantError``,
``export.ExportError``, ``icct.train.TrainError``, ...), with a message that names what is
wrong. The command line catches ``IcctError`` in one place and prints one ``icct: error:``
line with exit status 2; anything else that escapes is a bug (exit status 4).
"""

from __future__ import annotations


class IcctError(Exception):
    """Bad input: the message names what is wrong and, where it can, how to fix it."""
