# Uber Elevate's five planned vertiports around Dallas–Fort Worth (Park et al. 2023, Fig. 1).
# Coordinates: SPEC §1. Arrival rates (passengers per hour): SPEC §4 defaults — the airports and
# the Frisco–Dallas commute dominate, Fort Worth is quiet (paper Sec. V-C-2).
name: dallas
area_half_width_m: 32000.0   # Γ: the simulated area is x, y ∈ [-Γ, Γ] (paper Sec. IV-A-4)
vertiports:
  - {id: A, name: DFW Airport,           latitude: 32.8998, longitude: -97.0403, arrivals_per_h: 30.0}
  - {id: B, name: Fort Worth (downtown), latitude: 32.7555, longitude: -97.3308, arrivals_per_h: 8.0}
  - {id: C, name: Downtown Dallas,       latitude: 32.7767, longitude: -96.7970, arrivals_per_h: 24.0}
  - {id: D, name: Dallas Love Field,     latitude: 32.8471, longitude: -96.8518, arrivals_per_h: 20.0}
  - {id: E, name: Frisco,                latitude: 33.1507, longitude: -96.8236, arrivals_per_h: 18.0}
