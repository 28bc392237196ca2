# YADE side of bench/sim/compare_yade_bonded.sh: a bonded-sphere cube with the same body and
# bond counts as bbm's bonded cube (default 6,720 spheres, 12,672 cohesive interactions).
# Spheres of radius R on a simple cubic lattice NX x NY x NZ (spacing 2R(1 + 1e-2), so that the
# collider finds no unbonded contacts), CohFrictMat / CohFrictPhys (Law2_ScGeom6D_CohFrictPhys_CohesionMoment,
# moments on), bonds created explicitly on BONDS of the lattice's neighbour pairs (a uniform
# deterministic thinning of all of them, so the cube stays connected in 3D). Loading: a velocity
# field that compresses the cube along z (v_z = -RATE * z), gravity, Cundall damping 0.7, one thread.
# PLATES = 1 adds bbm's loading plates: two fixed boxes (Ig2_Box_Sphere_ScGeom6D, a non-cohesive
# material, so their contacts are frictional CohFrictPhys) touching the cube's bottom and top layers,
# the top one moving with the top layer's speed; their contacts are real interactions, counted.
# PLATES = fix: no walls and no velocity field; the bottom layer held fixed and the top layer moving
# down at 0.035 m/s (blockedDOFs), the rest at rest: the scene bbm's `fixity` regions give (the bonds
# are then every interaction in both codes).
# Prints one line with the interaction-steps per CPU-second.
# Usage: yade -n -j1 -x bench/sim/yade_bonded.py NX NY NZ BONDS STEPS [NB [PLATES]]
import sys, time, math

nx, ny, nz = (int(a) for a in sys.argv[1:4]) if len(sys.argv) > 3 else (16, 20, 21)
nbonds = int(sys.argv[4]) if len(sys.argv) > 4 else 12672
steps = int(sys.argv[5]) if len(sys.argv) > 5 else 1000
# optional: only the first NB lattice sites (z fastest), so that any body count fits a near-cubic lattice
nbodies = int(sys.argv[6]) if len(sys.argv) > 6 else nx * ny * nz
plates = len(sys.argv) > 7 and sys.argv[7] == "1"
fixity = len(sys.argv) > 7 and sys.argv[7] == "fix"
r = 25e-6
s = 2 * r * (1 + 1e-2)
mat = CohFrictMat(young=70e9, poisson=0.25, density=2650, frictionAngle=math.atan(0.5),
                  normalCohesion=290e6, shearCohesion=290e6, momentRotationLaw=True, isCohesive=True)
O.materials.append(mat)
idx = {}
for i in range(nx):
    for j in range(ny):
        for k in range(nz):
            if len(idx) < nbodies:
                idx[(i, j, k)] = O.bodies.append(utils.sphere((i * s, j * s, k * s), r, material=mat))
pairs = []
for i in range(nx):
    for j in range(ny):
        for k in range(nz):
            for d in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
                q = (i + d[0], j + d[1], k + d[2])
                if (i, j, k) in idx and q in idx:
                    pairs.append((idx[(i, j, k)], idx[q]))
total = len(pairs)
chosen = [p for m, p in enumerate(pairs) if (m + 1) * nbonds // total > m * nbonds // total]
rate = 10.0  # 1/s: a small compression so that every bond carries changing force and moment
if plates:
    # plate faces 1e-3 R inside the bottom and top layers (every sphere of those layers touches);
    # boxes half as thick as wide and long, centred on the lattice
    wall_mat = O.materials.append(CohFrictMat(young=70e9, poisson=0.25, density=2650,
                                              frictionAngle=math.atan(0.5), isCohesive=False))
    ztop = max(k for (_, _, k) in idx) * s
    cx, cy, hw = 0.5 * (nx - 1) * s, 0.5 * (ny - 1) * s, 0.5 * max(nx, ny) * s + r
    gap = 1e-3 * r
    bottom = O.bodies.append(utils.box((cx, cy, -r + gap - r), (hw, hw, r), fixed=True, material=wall_mat))
    top = O.bodies.append(utils.box((cx, cy, ztop + r - gap + r), (hw, hw, r), fixed=True, material=wall_mat))
    O.bodies[top].state.vel = Vector3(0, 0, -rate * ztop)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True, setCohesionOnNewContacts=False)],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True, always_use_moment_law=True)],
    ),
    NewtonIntegrator(damping=0.7, gravity=(0, 0, -9.81)),
]
for a, b in chosen:
    i = utils.createInteraction(a, b)
    i.phys.unp = i.geom.penetrationDepth  # the bond is unstressed at the lattice gap
made = sum(1 for i in O.interactions if i.isReal)
O.dt = 0.5 * utils.PWaveTimeStep()
if fixity:
    ktop = max(k for (_, _, k) in idx)
    for (i, j, k), b in idx.items():
        if k in (0, ktop):
            O.bodies[b].state.blockedDOFs = "xyzXYZ"
            O.bodies[b].state.vel = Vector3(0, 0, -0.035 if k == ktop else 0.0)
else:
    for b in O.bodies:
        if not (plates and b.id in (bottom, top)):
            b.state.vel = Vector3(0, 0, -rate * b.state.pos[2])
O.run(10, True)
after = sum(1 for i in O.interactions if i.isReal)
print("created %d, real after 10 steps %d" % (made, after))
t0 = time.process_time()
O.run(steps, True)
cpu = time.process_time() - t0
real = sum(1 for i in O.interactions if i.isReal)
walls = sum(1 for i in O.interactions if i.isReal and plates and (i.id1 in (bottom, top) or i.id2 in (bottom, top)))
# the timed steps' mean count (start and end; the plates' count can change as the layers move)
real_mean = 0.5 * (after + real)
print("yade bonded spheres: %d spheres, %d real interactions (%d with the plates; %d bonds requested of %d "
      "lattice pairs), %d steps, %.3f s cpu, %.3f ms/step, %.3e interaction-steps per cpu-s (%.3f us each)"
      % (len(O.bodies) - (2 if plates else 0), real, walls, nbonds, total, steps, cpu, 1e3 * cpu / steps,
         real_mean * steps / cpu, 1e6 * cpu / (real_mean * steps)))
