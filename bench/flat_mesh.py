"""fig06's flat wall (x = 0.4 m, y in ±0.15 m, z from 0.1 to 0.9 m) as a grid of about N
triangles, written as OBJ: the tessellated walls of bench/big_mesh.sh and bench/scale.py.

    python3 bench/flat_mesh.py PATH N
"""

import math
import sys


def write_obj(path, n):
    """Writes nz × ny cells of two triangles, about square (2·nz·ny ≈ n, nz/ny = 0.8/0.3);
    returns the triangle count 2·nz·ny."""
    ny = max(1, round(math.sqrt(n / 2 * 0.3 / 0.8)))
    nz = max(1, round(n / 2 / ny))
    with open(path, "w") as f:
        f.write(f"# flat wall x = 0.4, {2 * nz * ny} triangles\n")
        for i in range(nz + 1):
            z = 0.1 + 0.8 * i / nz
            for j in range(ny + 1):
                f.write(f"v 0.4 {-0.15 + 0.3 * j / ny!r} {z!r}\n")
        for i in range(nz):
            for j in range(ny):
                a = i * (ny + 1) + j + 1
                b, c, d = a + 1, a + ny + 1, a + ny + 2
                # Counter-clockwise seen from −x (the free side): normal −x.
                f.write(f"f {a} {c} {b}\nf {b} {c} {d}\n")
    return 2 * nz * ny


if __name__ == "__main__":
    write_obj(sys.argv[1], int(sys.argv[2]))
