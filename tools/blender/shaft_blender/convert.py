"""Unit and convention conversions between Blender 3.4 (Cycles) and shaft.

Pure Python (no bpy), so that the rules are one function each and the tests that render
both sides (tests/blender/) call the same code the exporter and importer use. Every rule
is documented in docs/blender.md, with the test that checks it.
"""

import math

# ---- lights ------------------------------------------------------------------------------
#
# Cycles (3.4) point and spot lights: a light of power P watts has the radiant intensity
# P / (4 pi) W/sr (the isotropic radiometric rule): a white Lambertian surface facing it at
# distance r has the radiance P / (4 pi r^2) / pi.  Spots have the same on-axis intensity as a
# point light of the same power (the cone does not concentrate it).
# Sun: Blender's strength is the irradiance in W/m^2, shaft's directional intensity, 1 : 1.
# tests/blender/test_light_units.py renders both sides and measures the ratio.

POINT_WATTS_PER_INTENSITY = 4.0 * math.pi


def point_watts_to_intensity(watts):
    """Blender point/spot power (W) -> shaft intensity (W/sr)."""
    return watts / POINT_WATTS_PER_INTENSITY


def intensity_to_point_watts(intensity):
    return intensity * POINT_WATTS_PER_INTENSITY


def sun_strength_to_intensity(strength):
    """Blender sun strength (W/m^2) -> shaft directional intensity (irradiance, W/m^2)."""
    return strength


def intensity_to_sun_strength(intensity):
    return intensity


# Spot cone: Blender's spot_size is the FULL cone angle; shaft's cone_angle the half angle.
# Blender's spot_blend b smooths the edge in cosine space: the profile is
# smoothstep((cos t - cos a) / ((1 - cos a) b)), a = half angle, which is shaft's
# smoothstep((cos t - cos a) / (cos(a - soft_edge) - cos a)) when
# cos(a - soft_edge) = cos a + (1 - cos a) b.  Shaft caps the half angle at 85 degrees.

SHAFT_MAX_CONE_DEG = 85.0


def spot_to_shaft(spot_size_rad, spot_blend):
    """(Blender spot_size in radians, spot_blend) -> (cone_angle, soft_edge) in degrees."""
    a = 0.5 * spot_size_rad
    ca = math.cos(a)
    inner = min(1.0, ca + (1.0 - ca) * max(0.0, min(1.0, spot_blend)))
    soft = a - math.acos(inner)
    return math.degrees(a), max(0.0, math.degrees(soft))


def shaft_to_spot(cone_angle_deg, soft_edge_deg):
    """(shaft cone_angle, soft_edge in degrees) -> (Blender spot_size in radians, spot_blend)."""
    a = math.radians(cone_angle_deg)
    ca = math.cos(a)
    inner = math.cos(max(0.0, a - math.radians(soft_edge_deg)))
    blend = (inner - ca) / (1.0 - ca) if ca < 1.0 else 0.0
    return 2.0 * a, max(0.0, min(1.0, blend))


# ---- camera ------------------------------------------------------------------------------
#
# shaft's camera: position, look-at point, up vector, VERTICAL field of view, resolution and
# pixel aspect (pixel width / height).  Blender's: a focal length (or angle) over a sensor
# whose width or height is fitted to the image (sensor_fit AUTO: the sensor width spans the
# larger of the image's two displayed extents; HORIZONTAL: the width; VERTICAL: the sensor
# height spans the height).  The displayed extents are resolution x pixel aspect.


def blender_vertical_fov(lens_mm, sensor_width, sensor_height, sensor_fit, res_x, res_y, aspect_x, aspect_y):
    """Vertical field of view (degrees) of a Blender perspective camera."""
    w = res_x * aspect_x
    h = res_y * aspect_y
    if sensor_fit == "AUTO":
        fit, size = ("HORIZONTAL" if w >= h else "VERTICAL"), sensor_width
    elif sensor_fit == "HORIZONTAL":
        fit, size = "HORIZONTAL", sensor_width
    else:
        fit, size = "VERTICAL", sensor_height
    half = 0.5 * size / lens_mm  # tan of the half angle along the fitted axis
    if fit == "HORIZONTAL":
        half *= h / w
    return math.degrees(2.0 * math.atan(half))


# A thin lens: Blender states the f-stop N of the focal length F (mm); the aperture's radius
# is F / (2N), in metres (1e-3 F), and in Blender units divided by the scene's unit scale
# (scale_length: metres per Blender unit).


def fstop_to_aperture(lens_mm, fstop, scale_length=1.0):
    """shaft's camera.aperture (a radius, world units) of a lens of lens_mm at f-stop fstop."""
    return 1e-3 * lens_mm / (2.0 * max(fstop, 1e-5)) / (scale_length or 1.0)


# The shutter: Blender states its length L in frames and where it lies against the frame
# (Cycles' motion_blur_position): CENTER [-L/2, L/2], START [0, L], END [-L, 0].


def blender_shutter(length, position):
    """shaft's camera.shutter [open, close] in frames around the frame."""
    if position == "START":
        return [0.0, float(length)]
    if position == "END":
        return [-float(length), 0.0]
    return [-0.5 * length, 0.5 * length]


def effective_resolution(res_x, res_y, percentage):
    """Blender renders res * percentage / 100, truncated."""
    return max(1, int(res_x * percentage / 100)), max(1, int(res_y * percentage / 100))


# ---- volumes -----------------------------------------------------------------------------
#
# Cycles' Principled Volume with Density D, Color c (grey) and Absorption Color a, reading the
# grid value d as its density attribute, has sigma_s = c D d and
# sigma_a = (1 - c)(1 - sqrt(a)) D d per Blender unit (its extinction is (c + (1 - c)(1 - sqrt a)) D d).
# shaft's physical model: sigma_s = density_scale d, sigma_a = absorption d.  So
# density_scale = c D and absorption = (1 - c)(1 - sqrt a) D, per channel (a coloured Color
# or Absorption Color gives [r, g, b], grey ones a number); the anisotropy is g.
# tests/blender/test_volume_units.py renders a box of dust both ways (c = 1).


def _rgb(v):
    """A number, or any sequence of at least 3 (a list, or bpy's RGBA property array)."""
    if isinstance(v, (int, float)):
        return [float(v)] * 3
    return [float(v[0]), float(v[1]), float(v[2])]


def _number_or_rgb(v):
    return v[0] if v[0] == v[1] == v[2] else v


def principled_volume_to_shaft(density, color, absorption_color):
    """Per channel: (density_scale, absorption), each a number when the channels agree
    (grey), else [r, g, b] (shaft's physical model takes both, docs/physical.md)."""
    c, a = _rgb(color), _rgb(absorption_color)
    ds = [ci * density for ci in c]
    ab = [max(0.0, 1.0 - ci) * max(0.0, 1.0 - math.sqrt(max(0.0, ai))) * density for ci, ai in zip(c, a)]
    return _number_or_rgb(ds), _number_or_rgb(ab)


def shaft_to_principled_volume(density_scale, absorption):
    """(density_scale, absorption), numbers or [r, g, b] -> (Density, Color (r, g, b),
    Absorption Color (r, g, b)), exact per channel: D = the largest sigma_t, Color = sigma_s / D,
    sqrt(Absorption Color) = 1 - sigma_a / (D - sigma_s)."""
    s, a = _rgb(density_scale), _rgb(absorption)
    total = max(si + ai for si, ai in zip(s, a))
    if total <= 0:
        return 0.0, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
    color = tuple(si / total for si in s)
    # Where sigma_s is all of D there is no absorption, whatever the Absorption Color: 0.
    absorb = tuple((1.0 - ai / (total - si)) ** 2 if total - si > 0 and ai < total - si else 0.0
                   for si, ai in zip(s, a))
    return total, color, absorb


# ---- OBJ axes ----------------------------------------------------------------------------
#
# Blender and shaft are both Z-up, right-handed; the exporter writes OBJ files in world axes
# (up_axis "z").  Blender's own OBJ exporter defaults to Y-up (forward -Z, up +Y): file
# (x, y, z) = world (x, z, -y); shaft reads those with "up_axis": "y".


def world_to_obj_yup(v):
    return (v[0], v[2], -v[1])


def obj_yup_to_world(v):
    return (v[0], -v[2], v[1])
