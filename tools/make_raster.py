"""Write configs/panel_raster.csv: a spray-painting raster over a flat panel, as a CAM tool
would export it (a point every 5 mm, the tool axis normal to the panel).

Run: python tools/make_raster.py

The panel lies at z = 0.25 m, 0.30 m by 0.60 m (x from 0.35 to 0.65 m, y from -0.30 to
0.30 m); six passes along y, 0.06 m apart in x, joined by short steps; the tool points
down (n = (0, 0, -1)). Columns: x, y, z, nx, ny, nz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STEP = 0.005  # [m] between points, as a CAM post-processor writes them


def raster() -> np.ndarray:
    xs = np.linspace(0.35, 0.65, 6)
    y0, y1 = -0.30, 0.30
    pts: list[tuple[float, float]] = []
    for k, x in enumerate(xs):
        ys = y0 + STEP * np.arange(round((y1 - y0) / STEP) + 1)
        if k % 2:
            ys = ys[::-1]
        pts.extend((x, y) for y in ys)
        if k + 1 < len(xs):  # the step to the next pass, at the same spacing
            x_next = xs[k + 1]
            for i in range(1, round((x_next - x) / STEP)):
                pts.append((x + i * STEP, ys[-1]))
    xy = np.array(pts)
    n = len(xy)
    return np.column_stack([xy, np.full(n, 0.25), np.zeros(n), np.zeros(n), -np.ones(n)])


def main() -> None:
    rows = raster()
    out = ROOT / "configs" / "panel_raster.csv"
    lines = ["x,y,z,nx,ny,nz"] + [",".join(f"{v:.6f}" for v in r) for r in rows]
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out} ({len(rows)} points)")


if __name__ == "__main__":
    main()
