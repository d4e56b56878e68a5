"""``gears view``: hand-object clips in the browser (viser); see :mod:`gears.viewer.app`."""
