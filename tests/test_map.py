import itertools
import math

import pytest
import yaml

from uam_torchrl.env.map import MapError, haversine_m, load_map

from conftest import DALLAS_SITES, write_map

# SPEC §1 great-circle distances in km.
SPEC_DISTANCES_KM = {
    ("A", "B"): 31.5, ("A", "C"): 26.5, ("A", "D"): 18.6, ("A", "E"): 34.4, ("B", "C"): 50.0,
    ("B", "D"): 45.9, ("B", "E"): 64.6, ("C", "D"): 9.4, ("C", "E"): 41.7, ("D", "E"): 33.9,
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
