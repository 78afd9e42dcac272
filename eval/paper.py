"""The paper's published numbers that evaluation prints beside ours (Ranjan & Kumari, Table I)."""

from __future__ import annotations

__all__ = ["PAPER_TABLE_I"]

#: Table I of the paper (error band 0.01): (convergence time [s], ITAE) per channel and scheme.
PAPER_TABLE_I: dict[tuple[str, str], tuple[float, float]] = {
    ("phi", "npftc"): (1.1548, 0.07193), ("phi", "nsmpdc"): (2.8756, 0.1019),
    ("theta", "npftc"): (1.0113, 0.08151), ("theta", "nsmpdc"): (1.8653, 0.1174),
    ("psi", "npftc"): (0.9275, 0.03104), ("psi", "nsmpdc"): (1.4536, 0.4366),
    ("z", "npftc"): (0.9275, 0.2169), ("z", "nsmpdc"): (1.4536, 1.1460),
}  # fmt: skip
