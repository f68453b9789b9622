"""Shadow rays toward point lights: a camera's picture of a bundled mesh, each shaded point
asking each light whether it sees it. A shadow ray starts at its light, so each light is a
point area's eye; fit_areas finds them. The picture is the same with and without the scene.

    .venv/bin/python examples/shadows.py [--mesh bunny] [--resolution 320 240] [--out out/shadows.png]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from timing import compare

import bvhlab
from bvhlab import workloads as W
from bvhlab.render import write_png


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", default="bunny")
    parser.add_argument("--resolution", type=int, nargs=2, default=(320, 240))
    parser.add_argument("--out", type=Path, default=Path("out/shadows.png"))
    args = parser.parse_args()
    mesh = bvhlab.load_mesh(bvhlab.scene_path(args.mesh))
    lights = W.default_lights(mesh)
    camera, hits, shadows = W.shadow_workload(mesh, lights, tuple(args.resolution))
    same = compare(mesh, shadows, "any", f"shadows on {args.mesh}")
    found = int(hits.hit.sum())
    glob = bvhlab.build_bvh(mesh)
    scene = bvhlab.Scene(mesh, bvhlab.fit_areas(shadows, bounds=mesh.bounds).areas)
    plain = W.shade(mesh, camera, hits, lights, ~glob.intersect(shadows, "any").hit.reshape(len(lights), found),
                    tuple(args.resolution))
    special = W.shade(mesh, camera, hits, lights, ~scene.trace(shadows, "any").hit.reshape(len(lights), found),
                      tuple(args.resolution))
    same &= np.array_equal(plain, special)
    print(f"picture {'identical' if np.array_equal(plain, special) else 'DIFFERENT'} with the specialised scene "
          f"-> {write_png(np.repeat(special[..., None], 3, axis=2), args.out)}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
