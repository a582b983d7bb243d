"""pyIDI's Lucas-Kanade on the recording bench_tracking --peer-dir wrote: point-frames per
second on one process and the RMS error against the rendered motion (truth.csv), printed
as one line "pyidi-lk POINTS FRAMES SECONDS PF_PER_S RMS" for tracking_side_by_side.sh.

Usage: pyidi_tracking.py DIR [--tol T]   (pyIDI and pyMRAW on PYTHONPATH)
"""
import sys
import time

import numpy as np
from pyidi import LucasKanade, VideoReader


def main():
    folder = sys.argv[1]
    tol = float(sys.argv[sys.argv.index("--tol") + 1]) if "--tol" in sys.argv else 1e-8
    subset = int(open(f"{folder}/subset.txt").read())
    points = np.loadtxt(f"{folder}/points.csv", delimiter=",").reshape(-1, 2)
    truth = np.loadtxt(f"{folder}/truth.csv", delimiter=",")[:, 1:]
    video = VideoReader(f"{folder}/recording.cih")

    def run(frame_range):
        lk = LucasKanade(video)
        lk.set_points(points)
        lk.configure(roi_size=(subset, subset), pad=2, max_nfev=20, tol=tol, int_order=3, verbose=0,
                     show_pbar=False, processes=1, frame_range=frame_range)
        start = time.perf_counter()
        d = lk.get_displacements()
        return d, time.perf_counter() - start

    run((0, 5))  # numba's compilation, outside the timing
    d, seconds = run("full")
    frames = d.shape[1] - 1
    estimated = d[:, 1:, :]  # (points, frames, [dy, dx])
    expected = truth[1 : frames + 1].reshape(frames, -1, 2).transpose(1, 0, 2)
    rms = float(np.sqrt(np.mean((estimated - expected) ** 2)))
    point_frames = d.shape[0] * frames
    print(f"pyidi-lk {d.shape[0]} {frames} {seconds:.3f} {point_frames / seconds:.0f} {rms:.4f}")


if __name__ == "__main__":
    main()
