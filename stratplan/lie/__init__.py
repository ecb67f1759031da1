"""The algebra of the paper's Section 2 (Eqs. 5-7): Lie brackets of fields, the P. Hall basis, the
free nilpotent Lie algebra and group (BCH), and backward P. Hall coordinates h' = A(h) v."""
from .algebra import FreeNilpotentLieAlgebra, HallElement, free_nilpotent_algebra, hall_basis, nilpotent_dimension, witt_dimension

__all__ = ["FreeNilpotentLieAlgebra", "HallElement", "free_nilpotent_algebra", "hall_basis", "nilpotent_dimension",
           "witt_dimension"]
