from .cell_list import NeighbourList, PairBlocks, build_neighbours, cell_order, full_list, plan_blocks

__all__ = ["NeighbourList", "PairBlocks", "build_neighbours", "cell_order", "full_list", "plan_blocks"]
