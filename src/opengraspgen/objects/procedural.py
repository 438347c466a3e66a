"""Procedural objects: shape families drawn from a seed, sized for the gripper (docs/design.md §4).

Every family is a function `(rng, width) -> manifold3d.Manifold` where `width` is the dimension
the gripper closes on, drawn as a fraction of its maximum opening; the other dimensions are
absolute (3-25 cm overall). Shapes are built with manifold3d, so booleans (mug, bowl, tube) give
one oriented 2-manifold. `sample_object` draws until the sample is one watertight body inside the
size window and graspable, so a family that sometimes draws a bad sample still yields an object.
The returned mesh is centred on its bounding-box centre (its mesh frame is otherwise arbitrary).
"""

from __future__ import annotations

from collections.abc import Callable

import manifold3d as mf
import numpy as np
import trimesh

# Facets around a circle: 32 keeps a 7 cm cylinder within 0.2 mm of the true surface while a
# whole object stays below ~5k faces (simulation, CoACD and ray casts all scale with faces).
SEGMENTS = 32
# Graspable width as a fraction of the gripper's max opening: below 0.3 the object is a stick
# the pads barely touch; above 0.85 there is no room for positioning error when closing.
WIDTH_RANGE = (0.3, 0.85)
# Overall size window (largest extent, m): docs/design.md §4 sizes objects for a parallel-jaw hand.
MIN_SIZE, MAX_SIZE = 0.03, 0.25
MAX_ATTEMPTS = 50

Family = Callable[[np.random.Generator, float], mf.Manifold]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


Vec3 = tuple[float, float, float]


def _box(size: Vec3, center: Vec3 = (0.0, 0.0, 0.0)) -> mf.Manifold:
    return mf.Manifold.cube(size, center=True).translate(center)


def _cylinder(h: float, r: float, r_top: float = -1.0) -> mf.Manifold:
    """Cylinder (or cone) along +z, base at z=0."""
    return mf.Manifold.cylinder(h, r, r_top, SEGMENTS)


def _revolve(profile: list[tuple[float, float]], segments: int = SEGMENTS) -> mf.Manifold:
    """Solid of revolution about z of a closed (r, z) polygon with r >= 0."""
    return mf.CrossSection([np.asarray(profile, float)]).revolve(segments)


def _torus(major: float, minor: float) -> mf.Manifold:
    """Torus about z, centred at the origin."""
    circle = mf.CrossSection.circle(minor, 16).translate((major, 0.0))
    return circle.revolve(SEGMENTS)


def box(rng: np.random.Generator, w: float) -> mf.Manifold:
    return _box((w, _u(rng, 0.03, 0.15), _u(rng, 0.03, 0.20)))


def cylinder(rng: np.random.Generator, w: float) -> mf.Manifold:
    return _cylinder(_u(rng, 0.03, 0.20), w / 2)


def sphere(rng: np.random.Generator, w: float) -> mf.Manifold:
    return mf.Manifold.sphere(w / 2, SEGMENTS)


def capsule(rng: np.random.Generator, w: float) -> mf.Manifold:
    # Hull of two spheres = a cylinder with hemispherical caps, without coplanar seams.
    half = _u(rng, 0.01, 0.08)
    ends = [mf.Manifold.sphere(w / 2, SEGMENTS).translate((0, 0, s * half)) for s in (-1, 1)]
    return mf.Manifold.batch_hull(ends)


def torus(rng: np.random.Generator, w: float) -> mf.Manifold:
    # The fingers close on the tube, so the tube (not the ring) gets the graspable width.
    minor = w / 2 * _u(rng, 0.35, 0.6)
    return _torus(_u(rng, minor + 0.015, 0.09), minor)


def cone(rng: np.random.Generator, w: float) -> mf.Manifold:
    # Truncated so the tip is a small flat disc rather than a needle.
    r = _u(rng, 0.02, 0.05)
    return _cylinder(_u(rng, 0.04, 0.15), r, r * _u(rng, 0.05, 0.4))


def ellipsoid(rng: np.random.Generator, w: float) -> mf.Manifold:
    semi_axes = (w / 2, _u(rng, 0.015, 0.06), _u(rng, 0.015, 0.10))
    return mf.Manifold.sphere(1.0, SEGMENTS).scale(semi_axes)


def bottle(rng: np.random.Generator, w: float) -> mf.Manifold:
    rb = w / 2
    rn = max(0.008, rb * _u(rng, 0.3, 0.6))
    hb, hs, hn = _u(rng, 0.06, 0.16), _u(rng, 0.01, 0.04), _u(rng, 0.015, 0.05)
    top = hb + hs + hn
    profile = [(0.0, 0.0), (rb, 0.0), (rb, hb), (rn, hb + hs), (rn, top), (0.0, top)]
    return _revolve(profile)


def mug(rng: np.random.Generator, w: float) -> mf.Manifold:
    r, h = w / 2, _u(rng, 0.06, 0.11)
    wall, floor = _u(rng, 0.003, 0.006), _u(rng, 0.004, 0.008)
    tube = _u(rng, 0.004, 0.007)
    loop = _u(rng, 0.015, min(0.03, h / 2 - tube - 0.005))
    # Handle: a torus standing in the xz-plane, centred on the wall so half of it is embedded.
    handle = _torus(loop, tube).rotate((90.0, 0.0, 0.0)).translate((r, 0.0, h / 2))
    cavity = _cylinder(h, r - wall).translate((0.0, 0.0, floor))
    return (_cylinder(h, r) + handle) - cavity


def bowl(rng: np.random.Generator, w: float) -> mf.Manifold:
    radius = _u(rng, 0.045, 0.10)
    wall, floor = _u(rng, 0.004, 0.008), _u(rng, 0.004, 0.008)
    z_base = -radius * _u(rng, 0.75, 0.9)  # flat foot: cut the sphere below this
    z_rim = radius * _u(rng, -0.3, 0.1)
    big = 4 * radius
    cube = (big, big, big)
    # Shell = outer solid minus inner solid, each cut flat below; the inner cut sits `floor`
    # higher so the bottom stays closed. Then everything above the rim is cut off.
    outer = mf.Manifold.sphere(radius, 2 * SEGMENTS) ^ _box(cube, (0, 0, z_base + big / 2))
    z_floor = z_base + floor
    inner = mf.Manifold.sphere(radius - wall, 2 * SEGMENTS) ^ _box(cube, (0, 0, z_floor + big / 2))
    return (outer - inner) ^ _box(cube, (0, 0, z_rim - big / 2))


def l_shape(rng: np.random.Generator, w: float) -> mf.Manifold:
    # Two bars in the xy-plane sharing a corner; the thickness (z) is the graspable width.
    a, b = _u(rng, 0.05, 0.15), _u(rng, 0.05, 0.15)
    wa, wb = _u(rng, 0.02, 0.05), _u(rng, 0.02, 0.05)
    return _box((a, wa, w), (a / 2, wa / 2, 0)) + _box((wb, b, w), (wb / 2, b / 2, 0))


def hammer(rng: np.random.Generator, w: float) -> mf.Manifold:
    length = _u(rng, 0.12, 0.22)
    handle = _cylinder(length, min(w / 2, _u(rng, 0.008, 0.018)))
    head_len, head_side = _u(rng, 0.06, 0.12), _u(rng, 0.02, 0.035)
    head = _box((head_len, head_side, head_side), (0, 0, length - head_side / 2))
    return handle + head


def blob(rng: np.random.Generator, w: float) -> mf.Manifold:
    # Convex hull of points on a randomly dented ellipsoid: irregular but always one convex body.
    n = int(rng.integers(24, 49))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axes = np.array([w / 2, _u(rng, 0.015, 0.06), _u(rng, 0.015, 0.08)])
    pts = d * axes * rng.uniform(0.7, 1.0, size=(n, 1))
    return mf.Manifold.hull_points(pts)


def tube(rng: np.random.Generator, w: float) -> mf.Manifold:
    r, h = w / 2, _u(rng, 0.04, 0.15)
    wall = _u(rng, 0.003, 0.008)
    return _cylinder(h, r) - _cylinder(h + 0.02, r - wall).translate((0, 0, -0.01))


FAMILIES: dict[str, Family] = {
    "box": box,
    "cylinder": cylinder,
    "sphere": sphere,
    "capsule": capsule,
    "torus": torus,
    "cone": cone,
    "ellipsoid": ellipsoid,
    "bottle": bottle,
    "mug": mug,
    "bowl": bowl,
    "l_shape": l_shape,
    "hammer": hammer,
    "blob": blob,
    "tube": tube,
}


def to_trimesh(m: mf.Manifold) -> trimesh.Trimesh:
    mesh = m.to_mesh64()
    verts = np.asarray(mesh.vert_properties, np.float64)[:, :3]
    return trimesh.Trimesh(verts, np.asarray(mesh.tri_verts, np.int64), process=True)


def _rejection(m: mf.Manifold, max_opening: float, max_faces: int) -> str:
    """Why a drawn sample is unusable ("" when it is fine)."""
    if m.status() != mf.Error.NoError or m.is_empty():
        return f"manifold error {m.status()}"
    if len(m.decompose()) != 1:
        return "several bodies"
    if m.num_tri() > max_faces:
        return f"{m.num_tri()} faces > {max_faces}"
    mesh = to_trimesh(m)
    if not mesh.is_watertight or mesh.volume <= 0:
        return "not watertight"
    size = float(mesh.extents.max())
    if not MIN_SIZE <= size <= MAX_SIZE:
        return f"size {size:.3f} m outside [{MIN_SIZE}, {MAX_SIZE}]"
    thin = float(mesh.bounding_box_oriented.primitive.extents.min())
    if thin > WIDTH_RANGE[1] * max_opening:
        return f"min extent {thin:.3f} m too wide"
    return ""


def sample_object(
    family: str, rng: np.random.Generator, max_opening: float, max_faces: int
) -> trimesh.Trimesh:
    """One object of `family` from `rng`: redraws until it is a single graspable watertight body."""
    if family not in FAMILIES:
        raise KeyError(f"unknown procedural family {family!r} (known: {sorted(FAMILIES)})")
    why = ""
    for _ in range(MAX_ATTEMPTS):
        width = max_opening * _u(rng, *WIDTH_RANGE)
        m = FAMILIES[family](rng, width)
        why = _rejection(m, max_opening, max_faces)
        if not why:
            mesh = to_trimesh(m)
            mesh.apply_translation(-mesh.bounds.mean(axis=0))
            return mesh
    raise RuntimeError(
        f"procedural family {family!r}: no valid sample in {MAX_ATTEMPTS} draws (last: {why})"
    )
