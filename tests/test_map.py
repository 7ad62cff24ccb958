import itertools
import math

import pytest
import yaml
from conftest import DALLAS_SITES, write_map

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.map import MapError, haversine_m, load_map, resolve_map_path

# SPEC §1 great-circle distances in km.
SPEC_DISTANCES_KM = {
    ("A", "B"): 31.5,
    ("A", "C"): 26.5,
    ("A", "D"): 18.6,
    ("A", "E"): 34.4,
    ("B", "C"): 50.0,
    ("B", "D"): 45.9,
    ("B", "E"): 64.6,
    ("C", "D"): 9.4,
    ("C", "E"): 41.7,
    ("D", "E"): 33.9,
}


def test_dallas_has_the_five_sites_inside_the_area():
    m = load_map("dallas")
    assert m.ids == ("A", "B", "C", "D", "E")
    assert m.area_half_width_m == 32_000.0
    for v in m.vertiports:
        assert abs(v.x_m) <= m.area_half_width_m and abs(v.y_m) <= m.area_half_width_m
    # The projection is centred on the bounding box of the sites.
    xs, ys = [v.x_m for v in m.vertiports], [v.y_m for v in m.vertiports]
    assert max(xs) + min(xs) == pytest.approx(0.0, abs=1.0)
    assert max(ys) + min(ys) == pytest.approx(0.0, abs=1.0)


@pytest.mark.parametrize("pair", sorted(SPEC_DISTANCES_KM))
def test_projected_and_great_circle_distances_match_spec(pair):
    m = load_map("dallas")
    i, j = m.index(pair[0]), m.index(pair[1])
    a, b = m.vertiports[i], m.vertiports[j]
    great_circle_m = haversine_m(a.latitude_deg, a.longitude_deg, b.latitude_deg, b.longitude_deg)
    assert great_circle_m / 1e3 == pytest.approx(SPEC_DISTANCES_KM[pair], abs=0.05)  # SPEC rounds to 0.1 km
    # The local projection keeps distances within 0.5 % over the area.
    assert m.distance_m(i, j) == pytest.approx(great_circle_m, rel=0.005)


def test_map_by_path(tmp_path):
    path = write_map(tmp_path, {"A": 1, "D": 2})
    m = load_map(path)
    assert m.ids == ("A", "D") and m.vertiports[1].arrivals_per_h == 2.0
    assert m.distance_m(0, 1) / 1e3 == pytest.approx(18.6, rel=0.01)


def _raw(tmp_path):
    path = write_map(tmp_path, {"A": 1, "C": 2, "D": 3})
    return path, yaml.safe_load(open(path))


def _rewrite(path, raw):
    with open(path, "w") as f:
        yaml.safe_dump(raw, f)


@pytest.mark.parametrize("field", ["name", "area_half_width_m", "vertiports"])
def test_missing_top_level_field_names_file_and_field(tmp_path, field):
    path, raw = _raw(tmp_path)
    del raw[field]
    _rewrite(path, raw)
    with pytest.raises(MapError, match=f"{path}.*'{field}'"):
        load_map(path)


@pytest.mark.parametrize("field", ["id", "name", "latitude", "longitude", "arrivals_per_h"])
def test_missing_site_field_names_file_site_and_field(tmp_path, field):
    path, raw = _raw(tmp_path)
    del raw["vertiports"][1][field]
    _rewrite(path, raw)
    with pytest.raises(MapError, match=rf"{path}.*vertiports\[1\].*'{field}'"):
        load_map(path)


def test_fewer_than_two_vertiports(tmp_path):
    path, raw = _raw(tmp_path)
    raw["vertiports"] = raw["vertiports"][:1]
    _rewrite(path, raw)
    with pytest.raises(MapError, match=f"{path}.*'vertiports'.*at least 2.*got 1"):
        load_map(path)


def test_site_outside_area(tmp_path):
    path = write_map(tmp_path, {"A": 1, "B": 1, "E": 1}, half_width_m=20_000.0)
    with pytest.raises(MapError, match=f"{path}.*outside the area.*'area_half_width_m'"):
        load_map(path)


@pytest.mark.parametrize(
    "field,value,match",
    [("latitude", 123.0, "latitude"), ("longitude", "west", "longitude"), ("arrivals_per_h", -1.0, "arrivals_per_h")],
)
def test_bad_site_values(tmp_path, field, value, match):
    path, raw = _raw(tmp_path)
    raw["vertiports"][0][field] = value
    _rewrite(path, raw)
    with pytest.raises(MapError, match=f"{path}.*{match}"):
        load_map(path)


def test_duplicate_ids_and_bad_area(tmp_path):
    path, raw = _raw(tmp_path)
    raw["vertiports"][1]["id"] = raw["vertiports"][0]["id"]
    _rewrite(path, raw)
    with pytest.raises(MapError, match="'id' must be unique"):
        load_map(path)
    path, raw = _raw(tmp_path)
    raw["area_half_width_m"] = -5
    _rewrite(path, raw)
    with pytest.raises(MapError, match="'area_half_width_m' must be > 0"):
        load_map(path)


def test_unreadable_or_unknown_files(tmp_path):
    with pytest.raises(MapError, match="does not exist"):
        load_map(tmp_path / "nope.yaml")
    with pytest.raises(MapError, match="not a packaged map"):
        load_map("atlantis")
    bad = tmp_path / "bad.yaml"
    bad.write_text("vertiports: [unclosed")
    with pytest.raises(MapError, match=f"{bad}.*not valid YAML"):
        load_map(bad)
    bad.write_text("- just a list")
    with pytest.raises(MapError, match="expected a mapping"):
        load_map(bad)


def test_haversine_against_known_value():
    # A quarter of the equator.
    assert haversine_m(0, 0, 0, 90) == pytest.approx(math.pi / 2 * 6_371_000.0)
    assert all(k in DALLAS_SITES for k in "ABCDE")
    assert len(list(itertools.combinations("ABCDE", 2))) == len(SPEC_DISTANCES_KM)


@pytest.mark.parametrize("field,value", [("latitude", 95.0), ("longitude", -200.0)])
def test_a_bad_coordinate_is_blamed_on_its_own_site(tmp_path, field, value):
    path, raw = _raw(tmp_path)
    raw["vertiports"][1][field] = value  # it would move the map centre and push site 0 off the area
    _rewrite(path, raw)
    site = raw["vertiports"][1]["id"]
    with pytest.raises(MapError, match=rf"vertiports\[1\] \({site}\): field '{field}' must be in"):
        load_map(path)


def test_the_dfw_metro_map_is_real_sourced_and_holds_the_papers_five():
    from uam_torchrl.env.maps import packaged_maps

    assert {"dallas", "dfw_metro"} <= set(packaged_maps())
    metro, dallas = load_map("dfw_metro"), load_map("dallas")
    assert metro.num_vertiports >= 20
    raw = yaml.safe_load(resolve_map_path("dfw_metro").read_text())
    assert all(site.get("source") for site in raw["vertiports"])
    paper = {v.id: (v.latitude_deg, v.longitude_deg, v.arrivals_per_h) for v in dallas.vertiports}
    assert {
        v.id: (v.latitude_deg, v.longitude_deg, v.arrivals_per_h) for v in metro.vertiports if v.id in paper
    } == paper
    env = UAMEnv(EnvConfig(map_file="dfw_metro", num_agents=30), num_envs=2, seed=0)  # every route exists
    assert env.reset()["agents", "observation"].shape[-1] == env.obs_layout.size


def test_a_generated_city_loads_is_reproducible_and_reachable(tmp_path):
    from uam_torchrl.env.maps import generate_city, write_map

    raw = generate_city(30, seed=4)
    assert raw == generate_city(30, seed=4) and raw != generate_city(30, seed=5)
    out = write_map(raw, tmp_path / "city.yaml", command="test")
    vmap = load_map(str(out))
    assert vmap.num_vertiports == 30 and vmap.area_half_width_m == raw["area_half_width_m"]
    spacing = min(vmap.distance_m(i, j) for i in range(30) for j in range(i + 1, 30))
    assert spacing >= 2_000.0 - 1.0
    assert sum(v.arrivals_per_h for v in vmap.vertiports) == pytest.approx(300.0, rel=0.01)
    env = UAMEnv(EnvConfig(map_file=str(out), num_agents=40), num_envs=2, seed=0)
    assert all(steps is not None for row in env.route_steps for steps in row)
    with pytest.raises(FileExistsError, match="exists already"):
        write_map(raw, out, command="test")


@pytest.mark.slow
@pytest.mark.parametrize(
    "args,message",
    [
        (["--vertiports", "1"], "--vertiports = 1 is not allowed; expected an integer >= 2"),
        (["--vertiports", "400", "--half-width-m", "5000"], "do not fit 2000 m apart"),
        (["--vertiports", "5", "--mean-arrivals-per-h", "-1"], "--mean-arrivals-per-h = -1.0 is not allowed"),
    ],
)
def test_the_generator_cli_names_bad_values(tmp_path, args, message):
    import subprocess
    import sys

    out = tmp_path / "city.yaml"
    done = subprocess.run(
        [sys.executable, "-m", "uam_torchrl.env.maps", "generate", *args, "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_the_generator_cli_writes_a_map_the_env_loads(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "city.yaml"
    command = [
        sys.executable,
        "-m",
        "uam_torchrl.env.maps",
        "generate",
        "--vertiports",
        "12",
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"env.map_file={out}" in done.stdout and "generate --vertiports 12 --seed 3" in out.read_text()
    assert load_map(str(out)).num_vertiports == 12
    again = subprocess.run(command, capture_output=True, text=True)
    assert again.returncode == 2 and "exists already" in again.stderr
