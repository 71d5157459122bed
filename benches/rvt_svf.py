"""The sky-view factor by the Relief Visualization Toolbox, for benches/skyview_vs_rvt.rs.

python3 rvt_svf.py DEM.npy CELL_METRES RADIUS_PIXELS OUT.npy

Reads a float32 height grid (NaN for voids), computes RVT's SVF with 16 directions and no
noise removal, writes it as float32 and prints the seconds the computation alone took.
"""

import sys
import time

import numpy as np
import rvt.vis


def main():
    dem_path, cell, radius, out_path = sys.argv[1:5]
    dem = np.load(dem_path)
    start = time.perf_counter()
    svf = rvt.vis.sky_view_factor(
        dem=dem,
        resolution=float(cell),
        compute_svf=True,
        compute_asvf=False,
        compute_opns=False,
        svf_n_dir=16,
        svf_r_max=int(radius),
        svf_noise=0,
    )["svf"]
    seconds = time.perf_counter() - start
    np.save(out_path, svf.astype(np.float32))
    print(seconds)


if __name__ == "__main__":
    main()
