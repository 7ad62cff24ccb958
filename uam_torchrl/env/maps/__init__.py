"""Packaged maps (``<name>.yaml`` beside this file) and a generator of synthetic cities.

``python -m uam_torchrl.env.maps generate --vertiports N --seed S --out city.yaml`` writes a map that
``env.map_file=city.yaml`` loads; ``python -m uam_torchrl.env.maps list`` lists the packaged ones.
"""

from __future__ import annotations

import math
import random
from pathlib import Path

import yaml

from uam_torchrl.env.map import EARTH_RADIUS_M, MapError, parse_map
from uam_torchrl.rundir import write_text_atomic

MAPS_DIR = Path(__file__).resolve().parent
DALLAS_CENTRE_DEG = (32.95, -97.0)
EDGE_MARGIN_M = 1_500.0  # more than half a step: a move toward the centre always stays inside


def packaged_maps() -> list[str]:
    return sorted(p.stem for p in MAPS_DIR.glob("*.yaml"))


def default_half_width_m(num_vertiports: int) -> float:
    """Γ = 32 km × (N/5)^¼: the Dallas area at N = 5, about the DFW metro's 45 km at N = 20, 68 km at
    N = 100. A wider metro, denser networks, and flights that still fit an hour's episode."""
    return round(32_000.0 * (num_vertiports / 5) ** 0.25, -2)


def _place_sites(rng: random.Random, count: int, half_width_m: float, min_spacing_m: float) -> tuple[list, list]:
    """(sites, centres): sites (x, y, centre index or None) around a few centres (Gaussian, σ = Γ/5)
    and some scattered uniformly, each at least ``min_spacing_m`` from the others and EDGE_MARGIN_M
    inside the area."""
    inner = half_width_m - EDGE_MARGIN_M
    centres = [
        (rng.uniform(-0.6, 0.6) * inner, rng.uniform(-0.6, 0.6) * inner)
        for _ in range(max(1, round(math.sqrt(count) / 2)))
    ]
    sites: list[tuple[float, float, int | None]] = []
    for _ in range(200 * count):
        if len(sites) == count:
            return sites, centres
        if rng.random() < 0.7:
            k = rng.randrange(len(centres))
            x, y = rng.gauss(centres[k][0], half_width_m / 5), rng.gauss(centres[k][1], half_width_m / 5)
        else:
            k, x, y = None, rng.uniform(-inner, inner), rng.uniform(-inner, inner)
        if abs(x) <= inner and abs(y) <= inner and all(math.hypot(x - a, y - b) >= min_spacing_m for a, b, _ in sites):
            sites.append((x, y, k))
    raise MapError(
        f"--vertiports {count} do not fit {min_spacing_m:.0f} m apart in an area of half-width "
        f"{half_width_m:.0f} m; give a larger --half-width-m or a smaller --min-spacing-m"
    )


def generate_city(
    num_vertiports: int,
    seed: int,
    *,
    half_width_m: float | None = None,
    mean_arrivals_per_h: float = 10.0,
    min_spacing_m: float = 2_000.0,
    centre_deg: tuple[float, float] = DALLAS_CENTRE_DEG,
) -> dict:
    """A synthetic city as a map mapping (the fields of a map YAML). Arrival rates follow a
    log-normal spread (σ = 0.8) scaled to ``mean_arrivals_per_h``, tripled for a cluster's nearest
    site (its downtown). Every ordered pair of sites is checked reachable on the move lattice."""
    from uam_torchrl.env.config import EnvConfig
    from uam_torchrl.env.routes import route_steps

    # Checked at the default step and landing radius; an env with others checks its own routes.
    defaults = EnvConfig()
    step_m = defaults.dt_s * defaults.aircraft.cruise_speed_m_s

    if isinstance(num_vertiports, bool) or not isinstance(num_vertiports, int) or num_vertiports < 2:
        raise MapError(f"--vertiports = {num_vertiports!r} is not allowed; expected an integer >= 2")
    half_width_m = default_half_width_m(num_vertiports) if half_width_m is None else float(half_width_m)
    if not half_width_m > 2 * EDGE_MARGIN_M:
        raise MapError(f"--half-width-m = {half_width_m!r} is not allowed; expected > {2 * EDGE_MARGIN_M:.0f}")
    if not mean_arrivals_per_h >= 0:
        raise MapError(f"--mean-arrivals-per-h = {mean_arrivals_per_h!r} is not allowed; expected >= 0")
    lat0, lon0 = centre_deg
    if not (-80 <= lat0 <= 80 and -180 <= lon0 <= 180):
        raise MapError(
            f"--centre = {centre_deg!r} is not allowed; expected a latitude in [-80, 80] and a longitude in [-180, 180]"
        )
    rng = random.Random(seed)
    for _ in range(20):
        sites, centres = _place_sites(rng, num_vertiports, half_width_m, min_spacing_m)
        downtowns = set()
        for k, (cx, cy) in enumerate(centres):
            members = [i for i, site in enumerate(sites) if site[2] == k]
            if members:
                downtowns.add(min(members, key=lambda i: math.hypot(sites[i][0] - cx, sites[i][1] - cy)))
        weights = [rng.lognormvariate(0.0, 0.8) * (3.0 if i in downtowns else 1.0) for i in range(len(sites))]
        scale = mean_arrivals_per_h * len(sites) / sum(weights)
        vertiports = [
            {
                "id": f"V{i:03d}",
                "name": f"synthetic site {i}",
                "latitude": round(lat0 + math.degrees(y / EARTH_RADIUS_M), 6),
                "longitude": round(lon0 + math.degrees(x / (EARTH_RADIUS_M * math.cos(math.radians(lat0)))), 6),
                "arrivals_per_h": round(w * scale, 2),
            }
            for i, ((x, y, _), w) in enumerate(zip(sites, weights))
        ]
        raw = {
            "name": f"city_n{num_vertiports}_seed{seed}",
            "area_half_width_m": half_width_m,
            "vertiports": vertiports,
        }
        routes = route_steps(parse_map(raw, source=raw["name"]), step_m, defaults.landing_radius_m)
        if all(r is not None for row in routes for r in row):
            return raw
    raise MapError(f"no layout of {num_vertiports} sites in 20 tries had every route; give a larger --half-width-m")


def write_map(raw: dict, out: str | Path, *, command: str) -> Path:
    """Write a map YAML (never over an existing file), headed by the command that made it."""
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"--out = {str(out)!r} exists already; choose another file (maps are never overwritten)")
    if out.suffix not in (".yaml", ".yml"):
        raise MapError(f"--out = {str(out)!r} is not allowed; expected a .yaml file")
    header = (
        f"# A synthetic city, not a real one: {command}\n"
        "# Sites around a few centres, log-normal arrival rates (each cluster's nearest site tripled),\n"
        "# every ordered pair reachable on the move lattice at the default step and landing radius.\n"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, header + yaml.safe_dump(raw, sort_keys=False, width=140, default_flow_style=None))
    return out
