"""Make the shipped heightmap robotnik_pin/data/scenarios/heightmaps/rough.npy (issue 10).

A smooth random field: seeded Gaussian noise on a 5 cm grid over x in [-1, 4] m, y in [-1, 1] m,
smoothed by a Gaussian filter of 15 cm and scaled to a peak of 2 cm, zero at the start of the
path (the robot starts on level ground). Its curvature stays far below the tyre's 1/R = 9 1/m.

    python scripts/make_rough_heightmap.py
"""

from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

OUT = Path(__file__).resolve().parents[1] / "robotnik_pin/data/scenarios/heightmaps/rough.npy"


def main() -> None:
    x = np.linspace(-1.0, 4.0, 101)
    y = np.linspace(-1.0, 1.0, 41)
    rng = np.random.default_rng(20261220)
    Z = gaussian_filter(rng.normal(size=(y.size, x.size)), sigma=3.0, mode="reflect")
    Z *= 0.02 / np.abs(Z).max()
    ramp = np.clip((x - 0.3) / 0.4, 0.0, 1.0)  # level under the robot at rest (x < 0.3 m)
    Z *= (ramp * ramp * (3.0 - 2.0 * ramp))[None, :]
    np.save(OUT, Z.astype(np.float64))


if __name__ == "__main__":
    main()
