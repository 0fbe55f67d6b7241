from .cell_list import (NeighbourList, PairBlocks, build_level_neighbours, build_neighbours, cell_order, full_list,
                        level_cell_order, level_ranges, max_displacement, plan_blocks, row_cap_hint,
                        rows_subset)

__all__ = ["NeighbourList", "PairBlocks", "build_level_neighbours", "build_neighbours", "cell_order", "full_list",
           "level_cell_order", "level_ranges", "max_displacement", "plan_blocks", "row_cap_hint",
           "rows_subset"]
