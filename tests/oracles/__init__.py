"""Pure-numpy forms of compiled algorithms, kept as test oracles (not a second engine)."""
