from .cell_list import NeighbourList, build_neighbours, cell_order

__all__ = ["NeighbourList", "build_neighbours", "cell_order"]
