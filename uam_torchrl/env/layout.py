"""Named index ranges of the observation and state vectors, so no code (or doc) hard-codes an offset."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Field:
    name: str
    size: int
    meaning: str


class VectorLayout:
    """An ordered list of fields laid end to end in one flat vector."""

    def __init__(self, fields: list[Field]):
        self.fields = tuple(fields)
        self.slices: dict[str, slice] = {}
        start = 0
        for f in self.fields:
            self.slices[f.name] = slice(start, start + f.size)
            start += f.size
        self.size = start

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    def table(self) -> list[tuple[str, str, str]]:
        """(index range, name, meaning) rows, as in docs/environment.md."""
        rows = []
        for f in self.fields:
            s = self.slices[f.name]
            rng = f"{s.start}" if f.size == 1 else f"{s.start}–{s.stop - 1}"
            rows.append((rng, f.name, f.meaning))
        return rows


def observation_layout(
    num_agents: int,
    num_vertiports: int,
    num_seats: int,
    *,
    nearest_aircraft: int | None = None,
    nearest_vertiports: int | None = None,
    vertiport_queues: bool = False,
) -> VectorLayout:
    """One agent's observation; ``nearest_*`` = k keeps only the k nearest, ``vertiport_queues`` adds
    the queue of each pad it sees (EnvConfig.observation)."""
    if nearest_aircraft is None:
        aircraft = Field(
            "aircraft_distance",
            num_agents - 1,
            "3-D distance/Γ to each other aircraft (agent order, self skipped); −1 beyond D_th in POMDP",
        )
    else:
        aircraft = Field(
            "aircraft_distance",
            nearest_aircraft,
            f"3-D distance/Γ to the {nearest_aircraft} nearest other aircraft (within D_th in POMDP), "
            "nearest first; −1 where there are fewer",
        )
    if nearest_vertiports is None:
        vertiports = Field(
            "vertiport_distance", num_vertiports, "3-D distance/Γ to each vertiport pad; −1 beyond D_th in POMDP"
        )
    else:
        vertiports = Field(
            "vertiport_distance",
            nearest_vertiports,
            f"3-D distance/Γ to the {nearest_vertiports} nearest pads (within D_th in POMDP), "
            "nearest first; −1 where there are fewer",
        )
    fields = [
        Field("position", 3, "own x/Γ, y/Γ, z/cruise altitude"),
        aircraft,
        vertiports,
        Field(
            "seat_destination",
            num_seats * num_vertiports,
            "per seat, one-hot destination vertiport of its passenger; all zero when the seat is empty",
        ),
        Field("energy", 1, "battery energy / capacity"),
        Field("airborne", 1, "1 in the air, 0 on a pad"),
        Field("time_left", 1, "remaining fraction of the episode"),
        Field("pad_queue", 1, "passengers waiting at the pad it stands on / queue capacity (0 airborne)"),
    ]
    if vertiport_queues:
        fields.append(
            Field(
                "vertiport_queue",
                vertiports.size,
                "passengers waiting at each pad of vertiport_distance (same order) / queue capacity; "
                "−1 where that distance reads −1",
            )
        )
    return VectorLayout(fields)


def egocentric_layout(
    num_seats: int, *, nearest_aircraft: int, nearest_vertiports: int, vertiport_queues: bool = False
) -> VectorLayout:
    """One agent's observation in its own frame (``EnvConfig.observation.frame = "egocentric"``):
    no entry names a pad or an aircraft by index, and the size depends on neither J nor N. Lengths
    are in units of D_th (``observation_range_m``), the same on every map."""
    k, m = nearest_vertiports, nearest_aircraft
    fields = [
        Field("energy", 1, "battery energy / capacity"),
        Field("airborne", 1, "1 in the air, 0 on a pad"),
        Field("time_left", 1, "remaining fraction of the episode"),
        Field("pad_queue", 1, "passengers waiting at the pad it stands on / queue capacity (0 airborne)"),
        Field(
            "vertiport_offset",
            2 * k,
            f"x, y of the {k} nearest pads relative to the aircraft / D_th, nearest first, pad by pad; "
            "0 where there are fewer",
        ),
        Field("vertiport_distance", k, "3-D distance / D_th to each of those pads; −1 where there are fewer"),
        Field("vertiport_rate", k, "each of those pads' mean passenger arrivals per minute; 0 where there are fewer"),
    ]
    if vertiport_queues:
        fields.append(
            Field(
                "vertiport_queue",
                k,
                "passengers waiting at each of those pads / queue capacity; −1 beyond D_th in POMDP and where "
                "there are fewer",
            )
        )
    fields += [
        Field(
            "destination_offset",
            2 * num_seats,
            "per seat, x, y of its passenger's destination relative to the aircraft / D_th; 0 for an empty seat",
        ),
        Field(
            "destination_distance", num_seats, "per seat, 3-D distance / D_th to its destination; −1 for an empty seat"
        ),
        Field(
            "aircraft_offset",
            3 * m,
            f"x, y, z of the {m} nearest other aircraft relative to it / D_th (within D_th in POMDP), nearest "
            "first; 0 where there are fewer",
        ),
        Field("aircraft_distance", m, "3-D distance / D_th to each of those aircraft; −1 where there are fewer"),
    ]
    return VectorLayout(fields)


def state_layout(
    num_agents: int, num_vertiports: int, num_seats: int, *, per_environment_maps: bool = False
) -> VectorLayout:
    """The critic's global state; ``per_environment_maps`` (EnvConfig.cities) appends where each
    environment's pads lie, which a map-order state otherwise leaves to the one map."""
    fields = [
        Field("services", num_agents, "passengers delivered so far by each aircraft / seats"),
        Field("visited", num_agents * num_vertiports, "1 if aircraft j has landed at vertiport n this episode"),
        Field(
            "seat_distance",
            num_agents * num_seats,
            "3-D distance/Γ from each aircraft to each seated passenger's destination; −1 for an empty seat",
        ),
        Field("position", num_agents * 3, "each aircraft's x/Γ, y/Γ, z/cruise altitude"),
        Field("energy", num_agents, "each aircraft's battery energy / capacity"),
        Field("airborne", num_agents, "1 if the aircraft is in the air"),
        Field("lost", num_agents, "1 if the aircraft ran out of energy in the air"),
        Field("queue_length", num_vertiports, "passengers waiting at each vertiport / queue capacity"),
        Field("time_left", 1, "remaining fraction of the episode"),
    ]
    if per_environment_maps:
        fields += [
            Field(
                "vertiport_position",
                2 * num_vertiports,
                "each pad's x/Γ, y/Γ in this environment's city; 0 where it has none",
            ),
            Field("vertiport_present", num_vertiports, "1 for a pad this environment's city has, 0 for one it lacks"),
        ]
    return VectorLayout(fields)
