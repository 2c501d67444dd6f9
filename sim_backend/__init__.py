"""Plant models (pure) and, later, the MAVLink emulator that wraps them."""
