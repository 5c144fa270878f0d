# Sec. V-A's single UAV and five POIs, with POIs that come and go (docs/extensions.md):
# POI 5 appears at t = 50 s, POI 2 (the centre one) moves along a path from t = 30 s to
# t = 90 s, POI 3 is removed at t = 100 s. Everything else as configs/single_uav.yaml.
name: single_uav_events
area: {lx: 2.5, ly: 4.5, lz: 3.0}
control_dt: 0.05
physics_dt: 0.005
horizon: 1.5
duration: 150.0
coverage_radius: 0.5        # sigma_max, as in Sec. V
pois:
  positions: [[0.5, 0.5], [2.0, 1.0], [1.25, 2.25], [0.5, 3.75], [2.0, 4.0]]
  xi0: 5.0
heat: {k_r: 1.0, k_d: 1.0, k_sigma: 0.314, sigma_min: 0.1, sigma_max: 0.5, H: 1.0}
events:
  max_pois: 6               # five initial POIs and one added (the default)
  add:
    - {t: 50.0, position: [2.0, 2.75], xi0: 8.0}      # POI 5
  move:
    - poi: 2
      t: 30.0
      path:
        - {t: 60.0, position: [0.6, 2.6]}
        - {t: 90.0, position: [1.0, 1.6]}
  remove:
    - {t: 100.0, poi: 3}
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
