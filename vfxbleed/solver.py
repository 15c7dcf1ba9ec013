"""The SPH solver: a fixed, visible order of steps over a frame's substeps.

What does not change during a bake lives in :class:`Scene` (parameters, colliders,
emitter bindings, spawn schedule); what does lives in :class:`ParticleState`. One
clock: a frame is split into substeps no longer than the report's 3 ms and the CFL
limit, and the last substep ends exactly on the frame time.

One substep (symplectic Euler, "kick then drift"), from t to t + dt:
 1. density (fluid + boundary from the colliders' queries), Tait pressure
 2. accelerations: pressure, boundary pressure, viscosity (one fused pass), surface
    tension, adhesion
 3. v += dt (a + g);  P += dt v;  age += dt
 4. colliders move to t + dt; particles past their lifetime expire and due slots are
    born at the emitters as they are at t + dt
 5. collider queries at the new positions (newborns included: one query per substep),
    collision response and film drag (newborns: the response only, with no friction)
 6. neighbour rows: the dead struck out, newborns and particles that moved far given
    fresh rows (a full rebuild only when that would cost more)
Births at t = 0 happen before the first substep.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .colliders.base import Collider, SurfaceQuery
from .colliders.response import contact
from .emitters import EmitterBinding, SpawnSchedule, spawn_positions
from .forces.adhesion import AdhesionTable, adhesion_acceleration
from .forces.boundary import HalfSpace, boundary_terms
from .forces.momentum import momentum_pass
from .forces.pressure import CHUNKS, density_pass
from .forces.surface_tension import surface_tension_acceleration
from .io.base import FrameData
from .kernels import KERNEL_IDS
from .neighbours import NeighbourList, count_within, make_room_among
from .numba_config import jit, pjit, prange
from .spawning.disk_offset import disk_offsets
from .spawning.gushing import gush_velocities
from .params import BakeParams
from .state import ParticleState


def barycentric(tri: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Barycentric weights (n, 3) of points (n, 3) in triangles (n, 3, 3)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, points - a
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    out = np.clip(np.stack([1.0 - v - w, v, w], axis=1), 0.0, 1.0)
    return out / out.sum(axis=1, keepdims=True)


def lagrange_derivative(ts: np.ndarray, ps: np.ndarray, t: float) -> np.ndarray:
    """d/dt at t of the polynomial through samples (ts (k,), ps (k, E, 3))."""
    k = len(ts)
    out = np.zeros_like(ps[0])
    for j in range(k):
        # derivative of the j-th Lagrange basis polynomial at t
        dl = 0.0
        for m in range(k):
            if m == j:
                continue
            term = 1.0 / (ts[j] - ts[m])
            for n in range(k):
                if n != j and n != m:
                    term *= (t - ts[n]) / (ts[j] - ts[n])
            dl += term
        out += dl * ps[j]
    return out

FRICTION_STEP = 0.003  # s: the report's fluid step, over which collision.friction applies


@dataclass
class Scene:
    """What stays fixed during a bake.

    params : all parameters
    colliders : surfaces the fluid cannot enter (ground, container, character)
    vertices, faces : the character mesh emitters are bound to (or None)
    binding : emitters on that mesh (or None)
    schedule : birth times of every particle slot (or None: no emitters)
    initial : particles present at t = 0 (validation scenes), or None
    adhesive : indices of the colliders blood adheres to (the character)
    """

    params: BakeParams
    colliders: list[Collider] = field(default_factory=list)
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    binding: EmitterBinding | None = None
    schedule: SpawnSchedule | None = None
    initial: ParticleState | None = None
    adhesive: list[int] = field(default_factory=list)

    @property
    def capacity(self) -> int:
        n = 0 if self.schedule is None else len(self.schedule.slot_emitter)
        return n + (0 if self.initial is None else len(self.initial))


class QueryBank:
    """Every collider's latest :class:`SurfaceQuery`, stacked: distance (C, n), normal
    (C, n, 3) ... over all slots, written in place (no per-substep allocation).
    ``bound[c, i]`` is a lower bound on particle i's distance to collider c; a particle
    is queried again only once it may have come within reach (``near``), so drops far
    from the character cost nothing."""

    def __init__(self, colliders: list[Collider], n: int, reach: float, margin: float):
        C = len(colliders)
        self.colliders = colliders
        self.reach, self.far = float(reach), float(reach + margin)
        self.closest = np.zeros((C, n, 3))
        self.normal = np.zeros((C, n, 3))
        self.distance = np.full((C, n), np.inf)
        self.velocity = np.zeros((C, n, 3))
        self.hit = np.zeros((C, n), dtype=bool)
        self.face = np.full((C, n), -1, dtype=np.int64)
        self.bound = np.zeros((C, n))
        self.planes = [hasattr(c, "plane") for c in colliders]
        self.plane_ids = np.flatnonzero(self.planes).astype(np.int64)
        self.views = [SurfaceQuery(self.closest[c], self.normal[c], self.distance[c],
                                   self.velocity[c], self.hit[c], self.face[c]) for c in range(C)]

    def __getitem__(self, c: int) -> SurfaceQuery:
        return self.views[c]

    def __len__(self) -> int:
        return len(self.views)

    def update(self, P: np.ndarray, slots: np.ndarray) -> None:
        """Query every collider for ``slots`` that may be within reach of it."""
        if self.plane_ids.size:  # every plane in one pass over the particles
            frames = [self.colliders[c].plane() for c in self.plane_ids]
            plane_query(P, slots, self.plane_ids, np.array([f[0] for f in frames], np.float64),
                        np.array([f[1] for f in frames], np.float64), self.reach,
                        self.closest, self.normal, self.distance, self.hit)
        for c, col in enumerate(self.colliders):
            if self.planes[c]:
                continue
            q = self.views[c]
            near = _clear_far(slots, self.bound[c], self.reach, q.hit, q.distance)
            if len(near) == 0:
                continue
            if hasattr(col, "query_raw"):  # a mesh: warp's answer scattered in one loop
                raw = col.query_raw(P[near], self.far)
                scatter_query(near, *raw, self.reach, self.far, self.bound[c], q.closest,
                              q.normal, q.distance, q.velocity, q.hit, q.face)
                continue
            sub = col.query(P[near], self.far)
            d = np.abs(sub.distance)
            within = sub.hit & (d <= self.reach)
            self.bound[c, near] = np.where(sub.hit, d, self.far)
            q.closest[near], q.normal[near], q.velocity[near] = sub.closest, sub.normal, sub.velocity
            q.distance[near] = np.where(within, sub.distance, np.inf)
            q.hit[near] = within
            if sub.face is not None:
                q.face[near] = sub.face

    def moved(self, live: np.ndarray, step: np.ndarray, skin_speed: list[float], dt: float
              ) -> None:
        """Particles ``live`` moved by ``step`` (k,) m and collider c's surface by up to
        skin_speed[c] dt: lower the distance bounds accordingly."""
        for c in range(len(self.colliders)):
            if not self.planes[c]:
                _lower(self.bound[c], live, step, skin_speed[c] * dt)

    def forget(self, slots: np.ndarray) -> None:
        """New particles: query them on the next update."""
        self.bound[:, slots] = 0.0


@jit
def _clear_far(slots, bound, reach, hit, distance):
    """Mark every slot a miss (hit False, distance inf) and return those whose distance
    bound is inside ``reach``: the ones to query. One compiled pass, where numpy's fancy
    indexing took three (about 40 us per substep for 2,500 particles)."""
    near = np.empty(len(slots), dtype=np.int64)
    k = 0
    for a in range(len(slots)):
        i = slots[a]
        hit[i] = False
        distance[i] = np.inf
        if bound[i] < reach:
            near[k] = i
            k += 1
    return near[:k]


@jit
def _lower(bound, live, step, skin):
    """bound[live[a]] -= step[a] + skin."""
    for a in range(len(live)):
        bound[live[a]] -= step[a] + skin


@jit
def plane_query(P, slots, ids, points, normals, reach, closest, normal_out, distance, hit):
    """Static planes' :class:`SurfaceQuery` for ``slots``, written in place into the
    bank's stacked arrays at the collider rows ``ids``: plane q through points[q] with
    unit normal normals[q]. Closest point and normal are written only where the plane
    is within ``reach`` (every reader looks at hits alone; the velocity stays zero), and
    a miss is written only where the last answer was a hit (a miss is always stored as
    hit False, distance inf): a particle far from five of a box's six walls costs five
    distances and no store (0.16 against 0.11 ms for six walls at 10k particles)."""
    for q in range(len(ids)):
        c = ids[q]
        nx, ny, nz = normals[q, 0], normals[q, 1], normals[q, 2]
        off = points[q, 0] * nx + points[q, 1] * ny + points[q, 2] * nz
        for a in range(len(slots)):
            i = slots[a]
            d = P[i, 0] * nx + P[i, 1] * ny + P[i, 2] * nz - off
            if abs(d) <= reach:
                hit[c, i] = True
                distance[c, i] = d
                closest[c, i, 0] = P[i, 0] - d * nx
                closest[c, i, 1] = P[i, 1] - d * ny
                closest[c, i, 2] = P[i, 2] - d * nz
                normal_out[c, i, 0] = nx
                normal_out[c, i, 1] = ny
                normal_out[c, i, 2] = nz
            elif hit[c, i]:
                hit[c, i] = False
                distance[c, i] = np.inf


@jit
def scatter_query(near, closest, normal, distance, velocity, face, hit, reach, far, bound,
                  q_closest, q_normal, q_distance, q_velocity, q_hit, q_face):
    """A mesh's raw answer for the slots ``near`` into the bank (as QueryBank.update does
    for other colliders): hits beyond ``reach`` count as misses; bound = |d|, or ``far``
    (the query's range) where nothing was found."""
    for a in range(len(near)):
        i = near[a]
        for k in range(3):
            q_closest[i, k] = closest[a, k]
            q_normal[i, k] = normal[a, k]
            q_velocity[i, k] = velocity[a, k]
        q_face[i] = face[a]
        d = float(distance[a])
        if hit[a]:
            bound[i] = abs(d)
            q_hit[i] = abs(d) <= reach
            q_distance[i] = d if abs(d) <= reach else np.inf
        else:
            bound[i] = far
            q_hit[i] = False
            q_distance[i] = np.inf


@jit
def fastest(v, slots):
    """Largest speed |v| (m/s) of the given slots (0 for none)."""
    m = 0.0
    for a in range(len(slots)):
        i = slots[a]
        m = max(m, v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2)
    return math.sqrt(m)


@pjit(light=True)
def kick_drift(P, v, acc, live, g, dt, step, age):
    """v += dt (acc + g); P += dt v; age += dt for live slots; step[a] = |dt v| (m).
    Returns the largest |acc + g| (m/s^2)."""
    amax = np.zeros(len(live))
    for a in prange(len(live)):
        i = live[a]
        ax, ay, az = acc[i, 0] + g[0], acc[i, 1] + g[1], acc[i, 2] + g[2]
        amax[a] = ax * ax + ay * ay + az * az
        v[i, 0] += dt * ax
        v[i, 1] += dt * ay
        v[i, 2] += dt * az
        P[i, 0] += dt * v[i, 0]
        P[i, 1] += dt * v[i, 1]
        P[i, 2] += dt * v[i, 2]
        age[i] += dt
        step[a] = dt * math.sqrt(v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2)
    return math.sqrt(amax.max()) if len(live) else 0.0


@jit
def _int_power(x, e):
    """x ** e for an integer e >= 0 by repeated squaring: a few multiplications, where
    pow() took a fifth of the 10k dam break's serial time (0.25 ms per step)."""
    y = 1.0
    while e > 0:
        if e & 1:
            y *= x
        x *= x
        e >>= 1
    return y


@jit
def pressure_and_boundary(rho, p, pr2, live, grad_b, rest_density, B, gamma, acc):
    """Tait pressure p (clamped at zero), pr2 = p / rho^2, and the boundary's mirrored
    pressure acceleration, acc_i = -2 p_i / rho_i^2 grad rho_b, for live slots: acc is
    written, not added to (it starts each substep here; clearing it with
    ``acc[live] = 0`` first took 0.09 ms at 10k particles)."""
    whole = gamma == math.floor(gamma)
    for a in range(len(live)):
        i = live[a]
        x = rho[i] / rest_density
        pi = max(B * ((_int_power(x, int(gamma)) if whole else x ** gamma) - 1.0), 0.0)
        p[i] = pi
        pr2[i] = pi / (rho[i] * rho[i])
        f = -2.0 * pr2[i]
        acc[i, 0] = f * grad_b[i, 0]
        acc[i, 1] = f * grad_b[i, 1]
        acc[i, 2] = f * grad_b[i, 2]


class Simulation:
    """Steps a :class:`Scene` through time. ``state`` is the live :class:`ParticleState`."""

    def __init__(self, scene: Scene, seed: int = 0):
        self.scene = scene
        p = scene.params
        self.rng = np.random.default_rng([seed, 0])
        self.radius = p.solver.particle_radius
        self.H = p.support_radius
        self.mass = p.particle_mass
        self.kind = KERNEL_IDS[p.solver.kernel]
        self.halfspace = HalfSpace.build(self.H, p.solver.kernel, p.particle_spacing)
        self.adhesion_table = AdhesionTable.build(p.adhesion, p.solver.support_ratio)
        self.gravity = float(np.linalg.norm(p.solver.gravity))
        self.g = np.asarray(p.solver.gravity, dtype=np.float64)
        self.query_distance = max(self.H, p.collision.expansion * self.radius)
        # whole rows only for the kernels that read them (surface tension and the
        # neighbour count of adhesion's scaling gather over every neighbour)
        full = p.surface_tension.method != "none" or (p.adhesion.method != "none"
                                                      and p.adhesion.neighbour_scaling)
        self.neighbours = NeighbourList(self.H, p.solver.neighbour_skin * self.H, full=full)
        self.state = ParticleState.allocate(scene.capacity)
        n_slots = 0 if scene.schedule is None else len(scene.schedule.slot_emitter)
        if scene.schedule is not None:
            self.state.emitter[:n_slots] = scene.schedule.slot_emitter
        if scene.initial is not None:
            init = scene.initial
            sl = slice(n_slots, n_slots + len(init))
            for name, arr in init.arrays().items():
                getattr(self.state, name)[sl] = arr
            self.state.id[sl] = self.state.new_ids(len(init))
        self.t = 0.0
        self.frame = 0
        n = len(self.state)
        self.acc = np.zeros((n, 3))
        self.rho_b = np.zeros(n)
        self.grad_b = np.zeros((n, 3))
        self.pr2 = np.zeros(n)
        self.half = np.zeros(n, dtype=np.int32)  # scratch of the pair passes
        self.part_rho = np.zeros((CHUNKS, n))
        self.part_acc = np.zeros((CHUNKS, n, 3))
        self.queries = QueryBank(scene.colliders, n, self.query_distance, self.H)
        self.ready = False  # births at t = 0 and the first queries are done
        self.substeps = 0
        self.max_acc = 0.0
        self.max_rel_speed = 0.0
        self.max_speed = 0.0
        self.moving = [c for c in scene.colliders if hasattr(c, "max_speed")]
        self.character = scene.colliders[scene.adhesive[0]] if scene.adhesive else None
        self.emitter_history: list[tuple[float, np.ndarray]] = []  # (t, (E, 3) positions)
        self._static_emitters = None
        self.swept = 0        # particles put back after the skin swept over them
        self.inside = 0       # particles found inside the skin after a substep's response
        self.max_depth = 0.0  # deepest such penetration, m

    # -- clock ---------------------------------------------------------------
    def max_substep(self) -> float:
        """Largest stable substep now (s): the report's cap, CFL, viscous, force and
        motion limits.

        CFL (Monaghan 1992): dt <= cfl h / (c0 + v_sig), v_sig the largest approach
        speed -v_ij . x_ij / |x_ij| of a neighbour pair: relative and approaching, so
        neither a drop falling as a whole nor one leaving the skin shortens the step. Motion: no particle
        moves more than one spacing per substep, so every surface it nears has been in
        its query band (4 r) on the way; and the skin moves at most 2 r per substep."""
        p = self.scene.params
        h = 0.5 * self.H
        dt = p.solver.substep
        dt = min(dt, p.solver.cfl * h / (p.fluid.speed_of_sound + self.max_rel_speed))
        if self.max_speed > 0:
            dt = min(dt, p.particle_spacing / self.max_speed)
        if p.fluid.viscosity > 0:
            dt = min(dt, 0.125 * h * h / p.fluid.viscosity)
        if self.max_acc > 0:
            dt = min(dt, 0.25 * math.sqrt(h / self.max_acc))
        for c in self.moving:
            # every particle the skin can sweep over was within the query band at the
            # start of the substep, so its side is known
            speed = c.max_speed()
            if speed > 0:
                dt = min(dt, 2.0 * self.radius / speed)
        return dt

    def run_frame(self) -> FrameData:
        """Advance one frame (1/fps) in substeps ending exactly on the frame time."""
        fps = self.scene.params.solver.fps
        self.frame += 1
        t_end = self.frame / fps
        while True:
            remaining = t_end - self.t
            if remaining <= 1e-12:
                break
            dt_max = self.max_substep()
            n = math.ceil(remaining / dt_max - 1e-9)
            dt = remaining / n
            self.substep(dt)
            if n == 1:
                break
        self.t = t_end
        return self.frame_data()

    def frame_data(self) -> FrameData:
        s = self.state
        live = s.alive
        return FrameData(
            frame=self.frame, time=self.t,
            P=s.P[live].astype(np.float32), v=s.v[live].astype(np.float32),
            id=s.id[live].copy(), age=s.age[live].astype(np.float32),
            life=np.minimum(s.life[live], np.finfo(np.float32).max).astype(np.float32),
            emitter=s.emitter[live].astype(np.int32),
            mesh_P=self.character.vertices.astype(np.float32) if self.moving else None,
        )

    # -- one substep ---------------------------------------------------------
    def substep(self, dt: float) -> None:
        p = self.scene.params
        s = self.state
        nb, bank = self.neighbours, self.queries
        if not self.ready:  # births at t = 0, the first rows and queries
            born, died = self.spawn()
            live = np.flatnonzero(s.alive)
            nb.update(s.P, live, born=born, died=died)
            bank.update(s.P, live)
            self.ready = True
        live = np.flatnonzero(s.alive)
        boundary_terms(live, bank.distance, bank.normal, bank.hit, self.halfspace.d,
                       self.halfspace.phi, self.halfspace.dphi, p.fluid.rest_density,
                       self.rho_b, self.grad_b)
        density_pass(s.P, live, nb.nbr, nb.cnt, self.mass, self.H, self.kind, self.rho_b,
                     s.density, nb.within, self.half, self.part_rho, nb.halves)  # 1
        acc = self.acc                                              # 2: written first here
        f = p.fluid
        pressure_and_boundary(s.density, s.pressure, self.pr2, live, self.grad_b,
                              f.rest_density,
                              f.rest_density * f.speed_of_sound ** 2 / f.tait_exponent,
                              f.tait_exponent, acc)
        self.max_rel_speed = momentum_pass(s.P, s.v, s.density, self.pr2, live, nb.nbr,
                                           self.half, self.mass, self.H, self.kind,
                                           f.viscosity, f.artificial_viscosity,
                                           f.speed_of_sound, acc, self.part_acc)
        surface_tension_acceleration(p.surface_tension, f, s.P, s.density, live, nb.nbr,
                                     nb.within, self.mass, self.H, self.kind, self.radius, acc)
        if p.adhesion.method != "none" and len(live):
            self.adhere(live, acc)
        step = np.empty(len(live))
        self.max_acc = kick_drift(s.P, s.v, acc, live, self.g, dt, step, s.age)  # 3
        self.t += dt
        for c in self.scene.colliders:
            c.set_time(self.t)
        bank.moved(live, step, [c.max_speed() if c in self.moving else 0.0
                                for c in self.scene.colliders], dt)
        born, died = self.spawn()                                   # 4
        everyone = np.flatnonzero(s.alive)
        if len(born):
            bank.forget(born)
            fresh = np.zeros(len(s), dtype=bool)
            fresh[born] = True
            old = live[s.alive[live] & ~fresh[live]]
        else:
            old = live[s.alive[live]] if len(died) else live
        bank.update(s.P, everyone)                                  # 5
        # friction is a fraction per report step (3 ms): the same flow whatever the substep
        friction = 1.0 - (1.0 - p.collision.friction) ** (dt / FRICTION_STEP)
        collided = np.zeros(len(s), dtype=bool)
        pushed = np.zeros(len(s))
        for ci in range(len(bank)):
            q = bank[ci]
            if ci in self.scene.adhesive and self.moving:
                self.put_back_swept(q, old)
            contact(s.P, s.v, old, q.normal, q.distance, q.velocity, q.hit, self.radius,
                    p.collision.restitution, friction, p.collision.film_band, collided, pushed)
            if len(born):  # newborns are kept outside too, their start velocity untouched
                contact(s.P, s.v, born, q.normal, q.distance, q.velocity, q.hit, self.radius,
                        p.collision.restitution, 0.0, 0.0, collided, pushed)
            if ci in self.scene.adhesive and self.moving and q.face is not None:
                # only a moving skin can sweep over a particle: static bakes skip the record
                self.remember_contacts(q, old)
        bank.moved(everyone, pushed[everyone], [0.0] * len(bank), dt)  # toward other surfaces
        nb.update(s.P, everyone, born=born, died=died)              # 6
        self.max_speed = fastest(s.v, everyone)
        self.substeps += 1

    def adhere(self, live: np.ndarray, acc: np.ndarray) -> None:
        """Adhesion toward the character for live particles near it."""
        p = self.scene.params
        s = self.state
        nb = self.neighbours
        for ci in self.scene.adhesive:
            q = self.queries[ci]
            idx = live[q.hit[live]]
            if len(idx) == 0:
                continue
            counts = None
            if p.adhesion.neighbour_scaling:
                counts = np.zeros(len(s), dtype=np.int64)
                count_within(s.P, idx, nb.nbr, nb.cnt, self.H, counts)
                counts = counts[idx]
            sub = SurfaceQuery(q.closest[idx], q.normal[idx], q.distance[idx], q.velocity[idx],
                               q.hit[idx])
            acc[idx] += adhesion_acceleration(p.adhesion, self.adhesion_table, s.P[idx], sub,
                                              self.radius, self.gravity, counts)

    def remember_contacts(self, q: SurfaceQuery, live: np.ndarray) -> None:
        """Record the closest skin point (triangle + barycentric) of particles outside it."""
        s = self.state
        near = live[q.hit[live] & (q.distance[live] > 0.0) & (q.face[live] >= 0)]
        if len(near) == 0:
            return
        c = self.character
        tri = c.vertices[c.faces[q.face[near]]]
        s.contact_face[near] = q.face[near]
        s.contact_bary[near] = barycentric(tri, q.closest[near])

    def put_back_swept(self, q: SurfaceQuery, live: np.ndarray) -> None:
        """Particles the moving skin swept over this substep (now inside it) go back to the
        side they came from: beside the skin point they were last near, as it is now, one
        radius out along that triangle's normal. (Pushing them to the closest point instead
        sends a particle a thin limb passed through out of the far side: tunnelling.)"""
        s = self.state
        inside = live[q.hit[live] & (q.distance[live] < 0.0)]
        if len(inside) == 0:
            return
        self.inside += len(inside)
        self.max_depth = max(self.max_depth, float(-q.distance[inside].min()))
        known = inside[s.contact_face[inside] >= 0]
        if len(known) == 0:
            return
        c = self.character
        tri = c.vertices[c.faces[s.contact_face[known]]]
        point = np.einsum("nk,nkj->nj", s.contact_bary[known], tri)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        vel = np.einsum("nk,nkj->nj", s.contact_bary[known],
                        c.vertex_velocities[c.faces[s.contact_face[known]]])
        s.P[known] = point + n * self.radius
        q.closest[known], q.normal[known], q.velocity[known] = point, n, vel
        q.distance[known] = self.radius * (1.0 - 1e-9)  # in contact: the response fixes v
        self.swept += len(known)

    def emitter_velocities(self, positions: np.ndarray) -> np.ndarray:
        """Start velocities (E, 3) m/s from the emitters' own motion (spawn.motion_velocity).

        displacement: (p(t) - p(t_prev)) / (t - t_prev), the report's;
        xu2013: derivative at t of the cubic through the current and three previous positions
        (Xu et al. 2013's trajectory tangent), exact for motions up to cubic in time.
        """
        if not self.moving:  # a static skin: emitters at rest, no trajectory to keep
            return np.zeros_like(positions)
        hist = self.emitter_history
        if not hist or hist[-1][0] != self.t:
            hist.append((self.t, positions.copy()))
            del hist[:-4]
        method = self.scene.params.spawn.motion_velocity
        if method == "none" or len(hist) < 2 or not self.moving:
            return np.zeros_like(positions)
        if method == "displacement" or len(hist) < 4:
            (t0, p0), (t1, p1) = hist[-2], hist[-1]
            return (p1 - p0) / (t1 - t0)
        ts = np.array([h[0] for h in hist])
        ps = np.stack([h[1] for h in hist])
        return lagrange_derivative(ts, ps, ts[-1])

    def make_room(self, P_new: np.ndarray, normal: np.ndarray, tries: int = 6) -> np.ndarray:
        """Spawn points (k, 3), each in turn moved out along its normal (k, 3), a spacing
        at a time, until no live particle nor an already placed new one is closer than
        0.8 spacings: blood welling out of a wound sits on the blood already there
        instead of overlapping it, which would blast both apart through the stiff
        equation of state (the report's "exploding" overlaps, 4.4)."""
        spacing = self.scene.params.particle_spacing
        return make_room_among(np.ascontiguousarray(P_new, dtype=np.float64),
                               np.ascontiguousarray(normal, dtype=np.float64), self.state.P,
                               np.flatnonzero(self.state.alive), 0.8 * spacing, spacing, tries)

    def spawn(self) -> tuple[np.ndarray, np.ndarray]:
        """Expire particles past their lifetime and give due slots a birth. Returns the
        slots born and the slots that died (a slot can be in both)."""
        sched = self.scene.schedule
        none = np.zeros(0, dtype=np.int64)
        if sched is None:
            return none, none
        s = self.state
        n = len(sched.slot_emitter)
        expired = np.flatnonzero(s.alive[:n] & (s.age[:n] >= s.life[:n]))
        s.alive[expired] = False
        due = sched.due(s.alive[:n], self.t)
        params = self.scene.params
        # on a moving mesh the emitters' trajectory is tracked every substep, births or not
        track = self.moving and params.spawn.motion_velocity != "none"
        if len(due) == 0 and not track:
            return none, expired
        if self.moving:
            P, normal = spawn_positions(self.character.vertices, self.scene.faces,
                                        self.scene.binding, self.radius, params.wound.offset)
        else:  # a static skin: the emitters never move
            if self._static_emitters is None:
                self._static_emitters = spawn_positions(self.scene.vertices, self.scene.faces,
                                                        self.scene.binding, self.radius,
                                                        params.wound.offset)
            P, normal = self._static_emitters
        motion = self.emitter_velocities(P)
        if len(due) == 0:
            return none, expired
        e = sched.slot_emitter[due]
        sp = params.spawn
        r = self.radius
        s.P[due] = P[e] + disk_offsets(normal[e], sp.disk_min * r, sp.disk_max * r, self.rng)
        s.P[due] = self.make_room(s.P[due], normal[e])
        s.v[due] = motion[e] + gush_velocities(normal[e], sp.gush_speed, sp.gush_cone_min,
                                               sp.gush_cone_max, self.rng)
        s.contact_face[due] = self.scene.binding.face[e]
        s.contact_bary[due] = self.scene.binding.bary[e]
        s.age[due] = self.t - sched.next_birth[due]
        s.life[due] = sched.lifetime
        s.alive[due] = True
        s.id[due] = s.new_ids(len(due))
        s.density[due] = params.fluid.rest_density
        s.pressure[due] = 0.0
        sched.advance(due)
        return due, expired

