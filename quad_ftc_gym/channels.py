"""Channel order, used everywhere: (z, phi, theta, psi) = (u1, u2, u3, u4). See docs/conventions.md."""

CHANNELS: tuple[str, str, str, str] = ("z", "phi", "theta", "psi")
ROTORS: tuple[str, str, str, str] = ("rotor1", "rotor2", "rotor3", "rotor4")
UNITS: dict[str, str] = {"z": "m", "phi": "rad", "theta": "rad", "psi": "rad"}
INPUT_UNITS: tuple[str, str, str, str] = ("N", "N m", "N m", "N m")
