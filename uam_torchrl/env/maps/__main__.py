"""python -m uam_torchrl.env.maps {generate,list}: see uam_torchrl/env/maps/__init__.py."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from uam_torchrl.env.map import MapError, load_map
from uam_torchrl.env.maps import DALLAS_CENTRE_DEG, generate_city, packaged_maps, write_map


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m uam_torchrl.env.maps")
    commands = parser.add_subparsers(dest="command", required=True)
    generate = commands.add_parser("generate", help="write a synthetic city map")
    generate.add_argument("--vertiports", type=int, required=True)
    generate.add_argument("--seed", type=int, default=0)
    generate.add_argument("--out", required=True, help="a new .yaml file")
    generate.add_argument("--half-width-m", type=float, default=None, help="Γ (default 32 km × (N/5)^¼)")
    generate.add_argument("--mean-arrivals-per-h", type=float, default=10.0)
    generate.add_argument("--min-spacing-m", type=float, default=2_000.0)
    generate.add_argument("--centre", type=float, nargs=2, metavar=("LAT", "LON"), default=DALLAS_CENTRE_DEG)
    commands.add_parser("list", help="the packaged maps")
    args = parser.parse_args(argv)
    if args.command == "list":
        for name in packaged_maps():
            vmap = load_map(name)
            print(f"{name:12s} {vmap.num_vertiports:4d} vertiports, Γ = {vmap.area_half_width_m / 1000:.0f} km")
        return 0
    if Path(args.out).exists():  # before the work, not after
        parser.error(f"--out = {args.out!r} exists already; choose another file (maps are never overwritten)")
    try:
        raw = generate_city(
            args.vertiports,
            args.seed,
            half_width_m=args.half_width_m,
            mean_arrivals_per_h=args.mean_arrivals_per_h,
            min_spacing_m=args.min_spacing_m,
            centre_deg=tuple(args.centre),
        )
        command = "python -m uam_torchrl.env.maps " + shlex.join(sys.argv[1:] if argv is None else argv)
        out = write_map(raw, args.out, command=command)
    except (MapError, FileExistsError) as error:
        print(f"python -m uam_torchrl.env.maps: error: {error}", file=sys.stderr)
        return 2
    rates = [v["arrivals_per_h"] for v in raw["vertiports"]]
    print(
        f"{out}: {len(rates)} vertiports, Γ = {raw['area_half_width_m'] / 1000:.1f} km, "
        f"{sum(rates):.0f} arrivals per hour (env.map_file={out})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
