# Sec. V-A, second test as the paper describes it ("a no-fly zone in the map that occludes a
# point of interest"): single_uav_nofly with the zone (d = 1.0 m) over the central POI 3. The
# NMPC is unaware of the zone; only the safety layer keeps the UAV out (32)-(34). The zone
# leaves 0.25 m gaps to the side walls of the 2.5 m wide map, and POI 3's coverage disc
# (rho = 0.5 m) lies wholly inside it, so POI 3 cannot be covered. Without the deadlock escape
# (agents.deadlock) the UAV stalls at the zone's edge (docs/extensions.md).
name: single_uav_nofly_center
area: {lx: 2.5, ly: 4.5, lz: 3.0}
control_dt: 0.05
physics_dt: 0.005
horizon: 1.5
duration: 150.0
coverage_radius: 0.5
pois:
  positions: [[0.5, 0.5], [2.0, 1.0], [1.25, 2.25], [0.5, 3.75], [2.0, 4.0]]
  xi0: 5.0
heat: {k_r: 1.0, k_d: 1.0, k_sigma: 0.314, sigma_min: 0.1, sigma_max: 0.5, H: 1.0}
no_fly_zones:
  - {center: [1.25, 2.25], radius: 1.0, covers_pois: true}
robots:
  - name: uav_0
    kind: uav
    start: [1.25, 0.3, 1.0]
    a_max: 2.0
    v_xy_max: 0.7
    v_z_max: 1.0
    K1: 50.0
    K2: 10.0
    safety: {enabled: true, collision: true, boundary: true, no_fly: true, gamma1: 0.7, gamma2: 0.7}
    nmpc: {k_v: 0.2, k_u: 0.0, k_r: 0.0, k_z: 1.0, z_d: 1.0, acc_continuity: true}
