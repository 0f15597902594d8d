"""What OpenVDB's vdb_render computes for a fog volume, checked by experiment.

Each check writes a tiny grid with pyopenvdb, renders it with vdb_render and compares a
pixel with a closed form (or with another render). docs/peer.md explains the model these
checks pin down; bench/peer_vdb_render.py relies on it to set up vdb_render so that it
renders the same single-scattering integral as shaft-render's physical model.

In vdb_render's own units (lengths in voxels, coefficients per voxel) the radiance of a
camera ray through a fog of density rho under a directional light of colour C is

    L = C * integral  s * rho(t) * T_view(t) * T_light(t) dt,   T = exp(-(s + a) * tau),

i.e. the physical single-scattering integral with sigma = coefficient / voxel size, an
isotropic phase 1/(4 pi) and irradiance E = 4 pi C.
"""
import math
import os
import subprocess
import tempfile

import numpy as np

from exrio import read_exr

try:
    import pyopenvdb as vdb
except ImportError:  # Debian: python3-openvdb
    vdb = None

H = 0.05  # voxel size of the test grids, world units


def write_grid(path, values, ijk=(3, 3, 3), voxel=H):
    """A FloatGrid (fog volume) whose voxel ijk + (i, j, k) holds values[i, j, k]."""
    g = vdb.FloatGrid()
    g.copyFromArray(np.ascontiguousarray(values, dtype=np.float32), ijk=ijk, tolerance=0)
    g.transform = vdb.createLinearTransform(voxelSize=voxel)
    g.gridClass = vdb.GridClass.FOG_VOLUME
    g.name = "density"
    vdb.write(path, grids=[g])


class Peer:
    """Runs vdb_render on one grid and returns the EXR channels."""

    def __init__(self, workdir):
        self.dir = workdir

    def render(self, grid, args):
        out = os.path.join(self.dir, "facts.exr")
        cmd = ["vdb_render", grid, out, "-compression", "none", "-cpus", "1"] + [str(a) for a in args]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        return read_exr(out)[0]


def _axis_view(c, z_eye, light_z, s, a, step=0.02, extra=()):
    """Camera on the +Z axis above (c, c) looking down -Z; 3x3 pixels, the centre pixel's
    ray is the axis."""
    return ["-res", "3x3", "-translate", f"{c},{c},{z_eye}", "-lookat", f"{c},{c},0", "-fov", "5",
            "-scatter", s, "-absorb", a, "-light", f"0,0,{light_z},1,1,1", "-gain", 0,
            "-cutoff", "1e-9", "-step", step, "-shadowstep", step] + list(extra)


def check_box_closed_forms(peer, d, out):
    """A homogeneous N^3 box seen along an axis. With the light toward +Z (behind the
    camera), light and view paths coincide: L = C s/(s+a) (1 - e^{-2 tau}) / 2; with the
    light toward -Z (behind the box) T_view T_light = e^{-tau} everywhere: L = C s N e^{-tau};
    alpha = 1 - e^{-tau}, tau = (s + a) N. This pins the light convention (-light points
    TOWARD the light), the per-voxel coefficients and E = 4 pi C."""
    n, s, a = 40, 0.05, 0.01
    grid = os.path.join(d, "box.vdb")
    write_grid(grid, np.ones((n, n, n)))
    c = (3 + (n - 1) / 2) * H
    tau = (s + a) * n
    front = peer.render(grid, _axis_view(c, 5, +1, s, a))
    back = peer.render(grid, _axis_view(c, 5, -1, s, a))
    out.append(("light toward +Z (toward the light), same side as the camera",
                front["R"][1, 1], s / (s + a) * -math.expm1(-2 * tau) / 2, 3e-3))
    out.append(("light toward -Z, behind the box", back["R"][1, 1], s * n * math.exp(-tau), 3e-3))
    out.append(("alpha = 1 - exp(-(s+a) N)", front["A"][1, 1], -math.expm1(-tau), 1e-4))
    return front, back


def check_integrator(peer, d, out):
    """vdb_render's sums exactly (RayTracer.h, VolumeRender): view samples at t_i = i dt
    from the eye; each adds C s/(s+a) T_i (1 - e^{-(s+a) rho_i dt}) T_light,i and then
    T_i+1 = T_i e^{-(s+a) rho_i dt}; the shadow ray's samples lie at k ds, k >= 1 (its t0 is
    a tiny epsilon, so the sample's own position is skipped: a right Riemann sum that
    underestimates tau_light by ~ (s+a) rho ds / 2 and makes the image brighter, first order
    in -shadowstep). Predicted here for the axis ray through the box of the first check."""
    n, s, a, dt, ds = 40, 0.05, 0.01, 0.7, 4.0
    st = s + a
    grid = os.path.join(d, "box.vdb")
    c = (3 + (n - 1) / 2) * H
    img = peer.render(grid, _axis_view(c, 5, +1, s, a)[:-4] + ["-step", dt, "-shadowstep", ds])
    rho = lambda z: np.clip(np.minimum(z - 2, 43 - z), 0, 1)  # trilinear profile, voxels 3..42  # noqa: E731
    z_eye = 5 / H

    def predict(k0):
        lum, trans = 0.0, 1.0
        for i in range(1, int(z_eye / dt) + 1):
            z = z_eye - i * dt
            r = float(rho(z))
            if r <= 0:
                continue
            ks = np.arange(k0, int((43 - z) / ds) + 2)
            tau_l = st * float(np.sum(rho(z + ks * ds))) * ds
            lum += s / st * trans * -math.expm1(-st * r * dt) * math.exp(-tau_l)
            trans *= math.exp(-st * r * dt)
        return lum

    right, left = predict(1), predict(0)
    out.append(("discrete sum, shadow samples at k ds, k >= 1 (step 0.7, shadowstep 4)", img["R"][1, 1],
                right, 1e-5))
    out.append(("... and not k >= 0 (the sample's own voxel): relative gap, expected > 1%",
                abs(left / img["R"][1, 1] - 1), None, (1e-2, math.inf)))


def check_voxel_units(peer, d, out, front):
    """Coefficients and steps are per voxel: the same box at twice the voxel size, seen
    from twice the distance, gives the same pixel."""
    n, s, a = 40, 0.05, 0.01
    grid = os.path.join(d, "box2.vdb")
    write_grid(grid, np.ones((n, n, n)), voxel=2 * H)
    c = (3 + (n - 1) / 2) * 2 * H
    big = peer.render(grid, _axis_view(c, 10, +1, s, a))
    out.append(("voxel size x2, camera x2: same radiance (per-voxel units)", big["R"][1, 1],
                front["R"][1, 1], 1e-5))


def check_gain_and_cutoff(peer, d, out, back):
    """-gain 0.2 (the default) divides the shadow optical depth by 1 + gain * t: not
    Beer-Lambert. -cutoff skips samples with density below it (a thin fog vanishes) and
    ends a ray when |T|^2 (RGB) < cutoff."""
    n, s, a = 40, 0.05, 0.01
    grid = os.path.join(d, "box.vdb")
    c = (3 + (n - 1) / 2) * H
    args = _axis_view(c, 5, -1, s, a)
    gained = peer.render(grid, args[:args.index("-gain")] + args[args.index("-gain") + 2:])
    out.append(("default -gain 0.2 brightens the shadowed box (ratio to gain 0, expected > 1.5)",
                gained["R"][1, 1] / back["R"][1, 1], None, (1.5, math.inf)))
    thin = os.path.join(d, "thin.vdb")
    write_grid(thin, np.full((n, n, n), 0.004))
    args = _axis_view(c, 5, +1, s, a)
    cut = peer.render(thin, args[:args.index("-cutoff")] + args[args.index("-cutoff") + 2:])
    kept = peer.render(thin, args)
    tau = (s + a) * n * 0.004
    out.append(("density 0.004 < default cutoff 0.005: black", cut["R"][1, 1] + cut["A"][1, 1], 0.0, 0.0))
    out.append(("density 0.004, cutoff 1e-9: closed form", kept["R"][1, 1],
                s / (s + a) * -math.expm1(-2 * tau) / 2, 3e-3))
    dense = peer.render(grid, _axis_view(c, 5, +1, 0.5, 0.0, extra=["-cutoff", "0.005"]))
    out.append(("tau = 20, cutoff 0.005: the ray ends at 3 T^2 < cutoff (alpha ~ 1 - sqrt(cutoff/3))",
                dense["A"][1, 1], 1 - math.sqrt(0.005 / 3), 2e-2))


def check_lattice(peer, d, out):
    """Samples lie on a fixed lattice t = k * step from the eye (index space, no jitter):
    moving the eye along the ray by a whole number of steps leaves the pixel unchanged; by a
    fraction of a step it changes. Density varies along z so that sample positions matter."""
    n = 40
    k = np.arange(n)
    vals = np.broadcast_to(0.5 + 0.5 * np.sin(k / 2.0), (n, n, n))
    grid = os.path.join(d, "wavy.vdb")
    write_grid(grid, vals)
    c = (3 + (n - 1) / 2) * H
    step = 4

    def pix(dz):
        return peer.render(grid, _axis_view(c, 5 + dz, +1, 0.05, 0.01, step=step))["R"][1, 1]

    base = pix(0)
    out.append(("eye moved by 2 whole steps: bit-identical pixel", pix(2 * step * H), base, 0.0))
    out.append(("eye moved by half a step: pixel changes (relative change, expected > 0.5%)",
                abs(pix(0.5 * step * H) / base - 1), None, (5e-3, math.inf)))


def check_trilinear(peer, d, out):
    """One active voxel (rho = 1) in the middle of a leaf, seen by an orthographic camera
    along -Z: tau(x, y) = (s+a) (1-|dx|)(1-|dy|), the integral of the trilinear tent
    (nearest-voxel lookup would give a flat square)."""
    vals = np.zeros((8, 8, 8))
    vals[4, 4, 4] = 1.0
    grid = os.path.join(d, "one.vdb")
    write_grid(grid, vals, ijk=(0, 0, 0))
    c = 4 * H
    w, frame = 21, 3.0  # pixel pitch 3/21 voxel: pixels on both sides of the centre
    st = 0.01
    img = peer.render(grid, ["-camera", "ortho", "-frame", frame * H, "-res", f"{w}x{w}",
                             "-translate", f"{c},{c},5", "-lookat", f"{c},{c},0", "-scatter", st,
                             "-absorb", 0, "-light", "0,0,1,1,1,1", "-gain", 0, "-cutoff", "1e-12",
                             "-step", 0.01, "-shadowstep", 8])  # alpha needs no shadow
    worst = 0.0
    for i in range(w):
        dx = (2 * (i + 0.5) / w - 1) * frame / 2
        for j in (w // 2, w // 2 - 2):
            dy = -(2 * (j + 0.5) / w - 1) * frame / 2
            tent = max(0.0, 1 - abs(dx)) * max(0.0, 1 - abs(dy))
            expect = -math.expm1(-st * tent)
            worst = max(worst, abs(img["A"][j, i] - expect) / -math.expm1(-st))
    out.append(("single voxel: alpha follows the trilinear tent (max error / peak)", worst, 0.0, 2e-2))


def check_camera(peer, d, out):
    """-fov is the HORIZONTAL field of view; -lookat aims the camera's -Z at the target with
    -up (default +Y) up; pixel (i, j) looks through (2(i+.5)/W - 1) tan(fov/2) right and
    (1 - 2(j+.5)/H) tan(fov/2) H/W up. A 40x40x4-voxel slab offset along +Y must appear in
    the upper part of the image with its edges where this mapping puts them."""
    vals = np.ones((40, 40, 4))
    grid = os.path.join(d, "slab.vdb")
    write_grid(grid, vals)
    c = (3 + 19.5) * H
    cy = c - 0.5
    w, h, fov = 201, 151, 40.0
    img = peer.render(grid, ["-res", f"{w}x{h}", "-translate", f"{c},{cy},5", "-lookat", f"{c},{cy},0",
                             "-fov", fov, "-scatter", 0.2, "-absorb", 0, "-light", "0,0,1,1,1,1",
                             "-gain", 0, "-cutoff", "1e-9", "-step", 0.05, "-shadowstep", 10])
    tau = -np.log1p(-img["A"])  # linear in the density, unlike alpha
    depth = 5 - (3 + 1.5) * H  # eye to the slab's mid-plane
    tan_h = math.tan(math.radians(fov / 2))
    tan_v = tan_h * h / w

    def edge(profile):
        """Fractional pixel positions where the profile crosses half its maximum."""
        half = profile.max() / 2
        idx = np.nonzero(np.diff(np.sign(profile - half)))[0]
        return [i + (half - profile[i]) / (profile[i + 1] - profile[i]) for i in idx]

    lo_x, hi_x = (2.5 * H - c) / depth, (42.5 * H - c) / depth  # the tent's half-height edges
    expect_x = [(t / tan_h + 1) * w / 2 - 0.5 for t in (lo_x, hi_x)]
    row = int(round((1 - 0.5 / depth / tan_v) * h / 2))  # a row through the slab
    got_x = edge(tau[row, :])
    out.append(("horizontal fov: slab's left edge column", got_x[0], expect_x[0], 0.3))
    out.append(("horizontal fov: slab's right edge column", got_x[-1], expect_x[1], 0.3))
    lo_y = (2.5 * H - cy) / depth  # slab's lower edge, below the view axis
    expect_row = (1 - lo_y / tan_v) * h / 2 - 0.5
    got_y = edge(tau[:, w // 2])
    out.append(("+Y up, vertical = horizontal x H/W: slab's lower edge row", got_y[-1], expect_row, 0.3))
    cos_top = 1 / math.hypot(1, tan_v * (1 - 1 / h))  # the top row's ray is slanted
    out.append(("slab (offset +Y) fills the top of the image: tau = 0.2 * 4 / cos", tau[0, w // 2], 0.8 / cos_top, 1e-3))


def check_leaf_boundary(peer, d, out):
    """A quirk: VolumeRayIntersector's spans cover leaf nodes as [origin, origin + 8] in
    index space while the trilinear sampler centres voxel i at i, so the density ramp below
    a run of voxels that starts exactly on a leaf boundary (a multiple of 8) is skipped:
    half a voxel of optical depth is lost per such face. tau = (s+a)(N - 1/2) here."""
    n, st = 40, 0.06
    grid = os.path.join(d, "aligned.vdb")
    write_grid(grid, np.ones((n, n, n)), ijk=(0, 0, 0))
    c = (n - 1) / 2 * H
    img = peer.render(grid, _axis_view(c, 5, +1, 0.05, 0.01))
    out.append(("box starting on a leaf boundary: tau = (s+a)(N - 1/2)", -math.log1p(-img["A"][1, 1]) / st,
                n - 0.5, 1e-3))


def verify(verbose=True):
    """Runs every check; returns (rows, ok). A row: (claim, measured, expected, tolerance),
    tolerance relative (a number) or an allowed interval for the measured value."""
    if vdb is None:
        raise RuntimeError("pyopenvdb is missing (Debian: apt-get install python3-openvdb)")
    rows = []
    with tempfile.TemporaryDirectory(prefix="peer_facts_") as d:
        peer = Peer(d)
        front, back = check_box_closed_forms(peer, d, rows)
        check_integrator(peer, d, rows)
        check_voxel_units(peer, d, rows, front)
        check_gain_and_cutoff(peer, d, rows, back)
        check_lattice(peer, d, rows)
        check_trilinear(peer, d, rows)
        check_camera(peer, d, rows)
        check_leaf_boundary(peer, d, rows)
    ok = True
    for claim, got, want, tol in rows:
        if isinstance(tol, tuple):
            good = tol[0] <= got <= tol[1]
            rel = None
        elif want is None or tol == 0.0 and want == 0.0:
            good = got == want if want is not None else False
            rel = None
        elif "column" in claim or "row" in claim:
            good = abs(got - want) <= tol
            rel = got - want
        else:
            rel = (got - want) / want if want != 0 else got
            good = abs(rel) <= tol
        ok &= bool(good)
        if verbose:
            unit = "px" if "column" in claim or "row" in claim else "rel"
            extra = f"  ({unit} {rel:+.2e})" if rel is not None else ""
            print(f"  {'ok ' if good else 'BAD'}  {claim}: {got:.6g}" +
                  (f" vs {want:.6g}" if want is not None else "") + extra)
    return rows, ok


if __name__ == "__main__":
    import sys
    sys.exit(0 if verify()[1] else 1)
