"""The snapshot series of a run folder: ``snapshots/snap_*.vtu`` (one ``.pvtu`` of rank pieces in
a distributed run), the walls' meshes (fixed walls once, moving curved walls at every snapshot)
and ``snapshots.pvd``, the time series ParaView opens."""
from __future__ import annotations

from pathlib import Path

SNAPSHOT_DIR = "snapshots"
PVD_FILE = "snapshots.pvd"
WALLS_FILE = f"{SNAPSHOT_DIR}/walls.vtu"


class Snapshots:
    """The series of one run folder ``out_dir`` (``comm``: a distributed run's, or None)."""

    def __init__(self, out_dir: Path | None, comm=None):
        self.out_dir = out_dir
        self.comm = comm
        self.writer = comm is None or comm.rank == 0  # the rank that writes the shared files
        self.series: list[tuple[float, str]] = []  # (t, file relative to out_dir)
        self.index = 0  # next snapshot file number
        self.statics: list[str] = []  # files shown at every time of the pvd (the walls)
        self.moving_walls: list = []  # moving curved wall groups, drawn at every snapshot
        self.moving_numbers: list = []  # their wall numbers (wall_crossings.csv, the meshes' ``wall``)
        self._fixed: list = []
        self._fixed_numbers: list = []
        self._bnd = None

    def _p(self, rel: str) -> Path:
        return self.out_dir / rel

    def write(self, state) -> None:
        """One snapshot of ``state`` (this rank's particles in a distributed run: collective)."""
        from .vtk import piece_file, write_pvtu, write_vtu

        if self.comm is not None:  # one piece per rank, and the .pvtu that holds them
            rel = f"{SNAPSHOT_DIR}/snap_{self.index:05d}.pvtu"
            if not self.writer:
                self._p(SNAPSHOT_DIR).mkdir(parents=True, exist_ok=True)
            write_vtu(self._p(piece_file(rel, self.comm.rank)), state.particles)
            self.comm.barrier()
            if not self.writer:  # the same list on every rank (the end of the run reads it)
                self.series.append((float(state.t), rel))
                self.index += 1
                return
            write_pvtu(self._p(rel), [Path(piece_file(rel, r)).name for r in range(self.comm.size)],
                       state.particles)
        else:
            rel = f"{SNAPSHOT_DIR}/snap_{self.index:05d}.vtu"
            write_vtu(self._p(rel), state.particles)
        if self.moving_walls:  # the moving walls at this snapshot's time
            from .vtk import curved_walls_mesh, moving_walls_file, write_mesh

            write_mesh(self._p(moving_walls_file(rel)), curved_walls_mesh(self.moving_walls, float(state.t),
                                                                          numbers=self.moving_numbers))
        self.series.append((float(state.t), rel))
        self.index += 1
        self.write_pvd()

    def write_pvd(self) -> None:
        from .vtk import write_pvd

        write_pvd(self._p(PVD_FILE), self.series, self.statics, moving=bool(self.moving_walls))

    def set_walls(self, bnd) -> bool:
        """The walls of the run (``bnd``, None: none): which curved groups move. True when there
        are fixed walls to write (:meth:`write_walls`)."""
        self._bnd = bnd
        curved = list(getattr(bnd, "curved", ()))
        self.moving_walls = [cw for cw in curved if cw.moving]
        self._fixed = [cw for cw in curved if not cw.moving]
        # the wall numbers of wall_crossings.csv: plane walls first, then the curved groups
        n_plane = len(bnd.walls) if bnd is not None else 0
        self.moving_numbers = [n_plane + k for k, cw in enumerate(curved) if cw.moving]
        self._fixed_numbers = [n_plane + k for k, cw in enumerate(curved) if not cw.moving]
        return bnd is not None and bool(bnd.walls or self._fixed)

    def write_walls(self, state) -> None:
        """snapshots/walls.vtu (plane walls and fixed curved groups), once per run folder (a resumed
        run keeps the file of its start). ``state``: the whole flow (None on the ranks that do not
        write)."""
        from .vtk import wall_clip_box, write_walls

        if state is None:
            self.statics = [WALLS_FILE]
            return
        bnd = self._bnd
        path = self._p(WALLS_FILE)
        path.parent.mkdir(parents=True, exist_ok=True)  # a resumed folder may have lost snapshots/
        lo_hi = wall_clip_box(bnd.walls, state.particles.real("x"), bnd.domain)
        if path.is_file() or write_walls(path, bnd.walls, *lo_hi, curved=self._fixed, numbers=self._fixed_numbers):
            self.statics = [WALLS_FILE]
