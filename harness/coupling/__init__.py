"""The coupler: the paper's alternating wind/grain iteration (section 2.3)."""
from .coupler import Coupler, CouplingResult, relax_sources

__all__ = ["Coupler", "CouplingResult", "relax_sources"]
