"""What the workload examples share: rays per second of a query through the global BVH alone,
through a scene specialised to the areas fit_areas finds (all of them, whatever the verdict),
and through Scene.from_rays (the areas that pay); the answers compared."""

import time

import numpy as np

import bvhlab


def rate(fn, rays, repeats=3):
    best = min(_seconds(fn) for _ in range(repeats))
    return len(rays) / best / 1e6


def _seconds(fn):
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def compare(mesh, rays, query, label):
    """Prints one table row per tracer and returns whether every answer matched the global BVH's."""
    glob = bvhlab.build_bvh(mesh)
    fitted = bvhlab.fit_areas(rays, bounds=mesh.bounds)
    every = bvhlab.Scene(mesh, fitted.areas)
    paying = bvhlab.Scene.from_rays(mesh, rays, query=query)
    reference = glob.intersect(rays, query)
    same = True
    print(f"{label}: {len(rays):,} rays, {query} hits; areas found: "
          + ", ".join(f"{a.kind} ({s:.0%})" for a, _, s in fitted))
    rows = [("global BVH (best order)", lambda: max(rate(lambda o=o: glob.intersect(rays, query, order=o), rays)
                                                    for o in bvhlab.bvh.ORDERS), reference),
            ("scene, every fitted area", lambda: rate(lambda: every.trace(rays, query), rays),
             every.trace(rays, query)),
            (f"Scene.from_rays ({len(paying.areas)} kept)", lambda: rate(lambda: paying.trace(rays, query), rays),
             paying.trace(rays, query))]
    for name, mrays, hits in rows:
        ok = np.array_equal(hits.hit, reference.hit) and (query != "closest" or np.array_equal(hits.t, reference.t))
        same &= ok
        print(f"  {name:32s} {mrays():8.2f} Mrays/s   answers {'identical' if ok else 'DIFFER'}")
    print("  (Embree on the same rays: python bench/vs_embree.py --only workloads)")
    return same
