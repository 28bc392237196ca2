# YADE side of bench/sim/compare_yade.sh: the same pack as sim/benches/pack.rs (cubes of edge
# 100 um split into 6 Kuhn tetrahedra, 2 um gaps, each tetrahedron inflated by INFLATE about its
# centroid so that face neighbours interpenetrate), YADE polyhedra (Ig2_Polyhedra_Polyhedra_PolyhedraGeom,
# Law2_PolyhedraGeom_PolyhedraPhys_Volumetric), one thread. Prints one line of rates.
# Usage: yade -n -j1 -x bench/sim/yade_pack.py N STEPS INFLATE
import sys, time, math
from yade import polyhedra_utils, log

# Polyhedra_support's do_intersect warns "Unhandled switch case" on nearly every candidate pair of this
# pack every step (~17,500 lines per step, session 21): writing them is not the contact's cost, so they
# are filtered at the source (YADE's log levels), not timed.
log.setLevel("Polyhedra_support.cpp", log.ERROR)

n = int(sys.argv[1]) if len(sys.argv) > 1 else 4
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 20
inflate = float(sys.argv[3]) if len(sys.argv) > 3 else 0.01
h, gap = 100e-6, 2e-6
mat = PolyhedraMat(density=2650, young=1e9, poisson=0.25, frictionAngle=math.atan(0.5))
O.materials.append(mat)
paths = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]]
for i in range(n):
    for j in range(n):
        for k in range(n):
            o = Vector3(i * (h + gap), j * (h + gap), k * (h + gap) + gap)
            corner = lambda c: o + Vector3(c & 1, (c >> 1) & 1, (c >> 2) & 1) * h
            for p in paths:
                v = [corner(c) for c in p]
                cen = (v[0] + v[1] + v[2] + v[3]) / 4.0
                v = [(x - cen) * (1.0 + inflate) for x in v]
                b = polyhedra_utils.polyhedra(mat, v=v)
                b.state.pos = cen
                O.bodies.append(b)
O.bodies.append(utils.wall(0, axis=2, sense=1, material=mat))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Polyhedra_Aabb(), Bo1_Wall_Aabb()], verletDist=2e-6),
    InteractionLoop(
        [Ig2_Polyhedra_Polyhedra_PolyhedraGeom(), Ig2_Wall_Polyhedra_PolyhedraGeom()],
        [Ip2_PolyhedraMat_PolyhedraMat_PolyhedraPhys()],
        [Law2_PolyhedraGeom_PolyhedraPhys_Volumetric()],
    ),
    NewtonIntegrator(damping=0.7, gravity=(0, 0, -9.81)),
]
O.dt = 1e-9
O.run(2, True)  # build interactions
t0 = time.process_time()
w0 = time.time()
O.run(steps, True)
cpu = time.process_time() - t0
wall = time.time() - w0
real = sum(1 for i in O.interactions if i.isReal)
allint = len(O.interactions)
nb = len(O.bodies) - 1
print("yade polyhedra pack%d inflate=%g: %d blocks, %d real interactions (%d total), %d steps, %.3f s cpu, "
      "%.3f ms/step, %.3e real-contact-steps/s (%.3f us each), %.3e body-steps/s"
      % (nb, inflate, nb, real, allint, steps, cpu, 1e3 * cpu / steps, real * steps / cpu,
         1e6 * cpu / (real * steps), nb * steps / cpu))
