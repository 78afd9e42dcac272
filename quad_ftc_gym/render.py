"""A small numpy rasteriser for ``render_mode="rgb_array"`` (no plotting library in the core).

Left: the airframe seen from a fixed oblique camera, arms and rotors rotated by (phi, theta, psi);
a rotor turns red while its effectiveness is reduced, its disc grows with its speed. Right: an
altitude gauge with the reference (green tick) and the vehicle (white bar).
"""

from __future__ import annotations

import math

import numpy as np

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.actuators import DEFAULT_MAX_ROTOR_SPEED

SIZE = 256
_BG = np.array([24, 26, 33], dtype=np.uint8)


def _rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    cf, sf, ct, st, cp, sp = (
        math.cos(phi),
        math.sin(phi),
        math.cos(theta),
        math.sin(theta),
        math.cos(psi),
        math.sin(psi),
    )
    return np.array(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def _project(p: np.ndarray) -> np.ndarray:
    # Oblique camera: 30 degrees above the horizon, looking along +y.
    el = math.radians(30.0)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    u = x
    v = z * math.cos(el) - y * math.sin(el)
    return np.stack([SIZE * 0.4 + u * 70.0, SIZE * 0.5 - v * 70.0], axis=-1)


def _line(img: np.ndarray, a: np.ndarray, b: np.ndarray, color: tuple[int, int, int], width: int = 2) -> None:
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))) + 1
    xs = np.linspace(a[0], b[0], n).round().astype(int)
    ys = np.linspace(a[1], b[1], n).round().astype(int)
    for dx in range(-(width // 2), width // 2 + 1):
        for dy in range(-(width // 2), width // 2 + 1):
            xx, yy = xs + dx, ys + dy
            ok = (xx >= 0) & (xx < img.shape[1]) & (yy >= 0) & (yy < img.shape[0])
            img[yy[ok], xx[ok]] = color


def _disc(img: np.ndarray, c: np.ndarray, r: float, color: tuple[int, int, int]) -> None:
    yy, xx = np.ogrid[: img.shape[0], : img.shape[1]]
    mask = (xx - c[0]) ** 2 + (yy - c[1]) ** 2 <= r * r
    img[mask] = color


def draw_frame(x: np.ndarray, obs: np.ndarray, info: np.ndarray) -> np.ndarray:
    """An (256, 256, 3) uint8 frame of state ``x`` (8,), observation (30,) and info row (31,)."""
    img = np.empty((SIZE, SIZE, 3), dtype=np.uint8)
    img[:] = _BG
    rot = _rotation(float(x[1]), float(x[2]), float(x[3]))
    arm = 1.0
    rotors = np.array([[arm, 0, 0], [0, arm, 0], [-arm, 0, 0], [0, -arm, 0]])  # rotors 1..4
    world = rotors @ rot.T
    pts = _project(world)
    centre = _project(np.zeros(3))
    nose = _project(rot @ np.array([0.5, 0, 0]))
    for k in range(4):
        _line(img, centre, pts[k], (180, 180, 190), 3)
    _line(img, centre, nose, (255, 200, 60), 3)
    speed = np.abs(info[D.I_ROTOR_SPEED : D.I_ROTOR_SPEED + 4])
    healthy = info[D.I_ROTOR_SIGMA : D.I_ROTOR_SIGMA + 4] >= 1.0
    for k in range(4):
        r = 6.0 + 10.0 * min(1.0, speed[k] / DEFAULT_MAX_ROTOR_SPEED)
        _disc(img, pts[k], r, (80, 200, 120) if healthy[k] else (230, 70, 60))
    # Altitude gauge, -1 m .. 3 m.
    x0, top, bottom = SIZE - 40, 20, SIZE - 20
    img[top:bottom, x0 : x0 + 12] = (60, 62, 72)

    def level(z: float) -> int:
        frac = (min(3.0, max(-1.0, z)) + 1.0) / 4.0
        return int(bottom - frac * (bottom - top))

    img[level(float(obs[D.O_R])) - 1 : level(float(obs[D.O_R])) + 2, x0 - 6 : x0 + 18] = (80, 220, 120)
    img[level(float(x[0])) - 2 : level(float(x[0])) + 3, x0 : x0 + 12] = (240, 240, 240)
    return img
