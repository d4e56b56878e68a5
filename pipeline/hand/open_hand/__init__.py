"""The open hand: an open, MANO-format right-hand model built from a parametric design (no licensed data)."""
